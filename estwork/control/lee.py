"""Lee et al. geometric SE(3) position controller (RotorS ``lee_position_controller``).

``F_des = −k_p e_p − k_v e_v + m g e3 + m a_ref`` (``e = state − reference``),
``b3 = F_des/‖F_des‖``, ``b1`` from the yaw reference, ``T = F_des · R e3``, then the
attitude loop and allocation of :mod:`estwork.control.attitude`.  Gains:
``lee_position_gain``, ``lee_velocity_gain`` (RotorS 6 and 4.7) and the attitude gains.
"""

from __future__ import annotations

import numpy as np

from estwork.control.attitude import angular_acceleration, attitude_matrix
from estwork.control.base import Command, Reference, VehicleState
from estwork.control.params import ControllerParams
from estwork.vehicle.allocation import Allocator
from estwork.vehicle.params import VehicleParams

__all__ = ["LeeController"]


class LeeController:
    """SE(3) tracking controller without integral action."""

    def __init__(self, gains: ControllerParams, vehicle: VehicleParams) -> None:
        self.m = vehicle.mass_kg
        self.grav = vehicle.gravity_mps2
        self.kp = np.asarray(gains.lee_position_gain, dtype=np.float64)
        self.kv = np.asarray(gains.lee_velocity_gain, dtype=np.float64)
        self.kr = np.asarray(gains.attitude_gain, dtype=np.float64)
        self.kw = np.asarray(gains.angular_rate_gain, dtype=np.float64)
        self.alloc = Allocator(vehicle)

    def reset(self) -> None:
        """Nothing to reset."""

    def command(self, state: VehicleState, ref: Reference, dt_s: float) -> Command:
        """Rotor speeds for one control period."""
        del dt_s
        R = attitude_matrix(state.q_wb)  # noqa: N806
        F = -self.kp * (state.p_wb - ref.p_w) - self.kv * (state.v_wb - ref.v_w)  # noqa: N806
        F = F + self.m * (self.grav * np.array([0.0, 0.0, 1.0]) + ref.a_w)  # noqa: N806
        b3 = F / np.linalg.norm(F)
        b1_ref = np.array([np.cos(ref.yaw_rad), np.sin(ref.yaw_rad), 0.0])
        b2 = np.cross(b3, b1_ref)
        b2 /= np.linalg.norm(b2)
        R_des = np.column_stack([np.cross(b2, b3), b2, b3])  # noqa: N806
        thrust = float(F @ R[:, 2])
        alpha = angular_acceleration(
            R, R_des, state.omega_b, np.zeros(3), self.kr, self.kw, self.alloc.inertia, zero_yaw_error=False
        )
        return Command(self.alloc.rotor_speeds(alpha, thrust), thrust)
