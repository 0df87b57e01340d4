"""The backstepping controller evaluated with numpy: the reference of the compiled step.

The formulas are those of :mod:`estwork.control.backstepping`; every product and function is
numpy's (OpenBLAS for the small matrix products), as the controller computed them before its
step was compiled.  Tests compare the compiled controller with this one bit for bit.
"""

from __future__ import annotations

import numpy as np

from estwork.control.attitude import (
    angular_acceleration,
    attitude_matrix,
    desired_rotation,
    yaw_of,
)
from estwork.control.base import Command, Reference, VehicleState
from estwork.control.params import ControllerParams
from estwork.vehicle.allocation import Allocator
from estwork.vehicle.params import VehicleParams

__all__ = ["NumpyBackstepping"]


class NumpyBackstepping:
    """Seed position/altitude backstepping + geometric attitude control + allocation."""

    def __init__(self, gains: ControllerParams, vehicle: VehicleParams) -> None:
        self.g = gains
        self.m = vehicle.mass_kg
        self.grav = vehicle.gravity_mps2
        self.alloc = Allocator(vehicle)
        self.kr = np.asarray(gains.attitude_gain, dtype=np.float64)
        self.kw = np.asarray(gains.angular_rate_gain, dtype=np.float64)
        self.chi = np.zeros(3)
        g = gains  # the gain vectors, made once (the gains are frozen)
        self._c = np.array([g.c_x, g.c_y, g.c_z])
        self._cd = np.array([g.c_xdot, g.c_ydot, g.c_zdot])
        self._lam = np.array([g.lambda_x, g.lambda_y, g.lambda_z])
        self._u_e = 1 - self._c * self._c + self._lam  # u = (1 − c² + λ) e + (c + c_ḋ) ė − c λ χ
        self._u_edot = self._c + self._cd
        self._u_chi = self._c * self._lam

    def reset(self) -> None:
        """Clear the integrals."""
        self.chi = np.zeros(3)

    def command(self, state: VehicleState, ref: Reference, dt_s: float) -> Command:
        """Rotor speeds for one control period."""
        g = self.g
        c, lam = self._c, self._lam
        e = ref.p_w - state.p_wb  # e_i = i_d − i
        self.chi += e * dt_s  # χ_i = ∫ e_i
        e_dot = c * e + ref.v_w + lam * self.chi - state.v_wb  # e_i̇ = c e + i̇_d + λ χ − i̇
        u = self._u_e * e + self._u_edot * e_dot - self._u_chi * self.chi
        R = attitude_matrix(state.q_wb)
        yaw = yaw_of(R)
        roll = float(np.arctan2(R[2, 1], R[2, 2]))
        pitch = float(np.arcsin(np.clip(-R[2, 0], -1.0, 1.0)))
        tilt = max(np.cos(roll) * np.cos(pitch), 0.5)
        thrust = self.m / tilt * (self.grav + u[2])  # T = m/(cos φ cos θ) · [g + …]
        thrust = max(thrust, 0.0)
        cy, sy = np.cos(yaw), np.sin(yaw)
        ux, uy = cy * u[0] + sy * u[1], -sy * u[0] + cy * u[1]  # world x/y terms in the yaw frame
        scale = self.m / max(thrust, 1e-6)
        pitch_d = float(np.clip(scale * ux, -g.max_tilt_rad, g.max_tilt_rad))
        roll_d = float(np.clip(-scale * uy, -g.max_tilt_rad, g.max_tilt_rad))
        yaw_err = (ref.yaw_rad - yaw + np.pi) % (2 * np.pi) - np.pi
        yaw_rate = g.yaw_gain * yaw_err
        R_des = desired_rotation(roll_d, pitch_d, yaw)
        alpha = angular_acceleration(
            R,
            R_des,
            state.omega_b,
            np.array([0.0, 0.0, yaw_rate]),
            self.kr,
            self.kw,
            self.alloc.inertia,
            zero_yaw_error=True,
        )
        return Command(self.alloc.rotor_speeds(alpha, thrust), thrust, roll_d, pitch_d, yaw_rate)
