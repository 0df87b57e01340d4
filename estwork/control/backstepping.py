"""The seed's integral backstepping position and altitude controller (EuRoC 2014 C3 slides).

With tracking errors ``e_i = i_d − i``, integrals ``χ_i = ∫ e_i`` and speed errors
``e_i̇ = c_i e_i + i̇_d + λ_i χ_i − i̇`` (gains ``c_i``, ``c_i̇``, ``λ_i`` > 0):

    T  = m / (cos φ cos θ) · [g + (1 − c_z² + λ_z) e_z + (c_z + c_ż) e_ż − c_z λ_z χ_z]
    θ_d =  (m/T) [(1 − c_x² + λ_x) e_x + (c_x + c_ẋ) e_ẋ − c_x λ_x χ_x]
    φ_d = −(m/T) [(1 − c_y² + λ_y) e_y + (c_y + c_ẏ) e_ẏ − c_y λ_y χ_y]

(the slide's thrust line has "=" where "·" is meant).  The x/y terms are rotated into
the yaw frame before they become pitch and roll; the yaw rate is ``k_ψ (ψ_d − ψ)``.
The attitude loop and allocation are :mod:`estwork.control.attitude`.

Gain names in the scenario TOML (``[controller]``) and their slide symbols:
``c_x, c_xdot, lambda_x`` = c_x, c_ẋ, λ_x (likewise y, z); ``attitude_gain`` = K_p and
``angular_rate_gain`` = K_d of the attitude controller (divided by the inertia).
"""

from __future__ import annotations

import numpy as np

from estwork.control.base import Command, Reference, VehicleState
from estwork.control.kernels import backstepping_step, pack_gains
from estwork.control.params import ControllerParams
from estwork.vehicle.allocation import Allocator
from estwork.vehicle.params import VehicleParams

__all__ = ["BacksteppingController"]


def _f64(v: object) -> np.ndarray:
    """``v`` as a float64 array (no copy when it is one)."""
    return np.asarray(v, dtype=np.float64)


class BacksteppingController:
    """Seed position/altitude backstepping + geometric attitude control + allocation.

    The step is compiled (:func:`estwork.control.kernels.backstepping_step`); its numbers
    are those of the formulas above evaluated with numpy, bit for bit.
    """

    def __init__(self, gains: ControllerParams, vehicle: VehicleParams) -> None:
        self.g = gains
        self.m = vehicle.mass_kg
        self.grav = vehicle.gravity_mps2
        self.alloc = Allocator(vehicle)
        self.kr = np.asarray(gains.attitude_gain, dtype=np.float64)
        self.kw = np.asarray(gains.angular_rate_gain, dtype=np.float64)
        self.chi = np.zeros(3)
        g = gains
        self.gain_vector = pack_gains(
            np.array([g.c_x, g.c_y, g.c_z]),
            np.array([g.c_xdot, g.c_ydot, g.c_zdot]),
            np.array([g.lambda_x, g.lambda_y, g.lambda_z]),
            self.kr,
            self.kw,
            self.m,
            self.grav,
            g.max_tilt_rad,
            g.yaw_gain,
        )
        self.pinv = np.ascontiguousarray(self.alloc.pinv)  # A⁺ as the compiled step reads it
        self._n_rotors = self.pinv.shape[0]

    def reset(self) -> None:
        """Clear the integrals."""
        self.chi = np.zeros(3)

    def command(self, state: VehicleState, ref: Reference, dt_s: float) -> Command:
        """Rotor speeds for one control period."""
        w = np.empty(self._n_rotors)
        thrust, roll_d, pitch_d, yaw_rate = backstepping_step(
            _f64(state.p_wb),
            _f64(state.v_wb),
            _f64(state.q_wb),
            _f64(state.omega_b),
            _f64(ref.p_w),
            _f64(ref.v_w),
            float(ref.yaw_rad),
            float(dt_s),
            self.chi,
            self.gain_vector,
            self.pinv,
            self.alloc.inertia,
            self.alloc.w_max_sq,
            w,
        )
        return Command(w, thrust, roll_d, pitch_d, yaw_rate)
