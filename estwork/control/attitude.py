"""Geometric attitude control and rotor allocation (the contest VM's ``AttitudeController``).

``e_R = ½ vee(R_desᵀ R − Rᵀ R_des)`` (yaw component zeroed: yaw is rate-controlled),
``e_ω = ω − Rᵀ R_des ω_des``, angular acceleration ``α = −(K_R/J) e_R − (K_ω/J) e_ω``
(gains divided by the inertia, so that tuning does not depend on it), then
``ω² = A⁺ [J α; T]`` with ``A⁺ = Aᵀ (A Aᵀ)⁻¹`` and ω² clipped to the motor range.
"""

from __future__ import annotations

import numpy as np

from estwork.conventions import rotmat
from estwork.sim.params import VehicleParams
from estwork.sim.vehicle import allocation_matrix
from estwork.typing import FloatArray

__all__ = ["Allocator", "angular_acceleration", "desired_rotation", "vee"]


def vee(M: FloatArray) -> FloatArray:  # noqa: N803
    """The vector of a skew-symmetric matrix, shape (3,)."""
    return np.array([M[2, 1], M[0, 2], M[1, 0]])


def _rx(a: float) -> FloatArray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _ry(a: float) -> FloatArray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rz(a: float) -> FloatArray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def yaw_of(R: FloatArray) -> float:  # noqa: N803
    """Yaw of a rotation matrix (ZYX) [rad]."""
    return float(np.arctan2(R[1, 0], R[0, 0]))


def desired_rotation(roll_rad: float, pitch_rad: float, yaw_rad: float) -> FloatArray:
    """``R_des = Rz(yaw) Rx(roll) Ry(pitch)`` as the RotorS roll-pitch-yawrate-thrust controller."""
    return _rz(yaw_rad) @ _rx(roll_rad) @ _ry(pitch_rad)


def angular_acceleration(
    R: FloatArray,  # noqa: N803
    R_des: FloatArray,  # noqa: N803
    omega_b: FloatArray,
    omega_des_b: FloatArray,
    attitude_gain: FloatArray,
    rate_gain: FloatArray,
    inertia: FloatArray,
    *,
    zero_yaw_error: bool,
) -> FloatArray:
    """``α = −(K_R/J) e_R − (K_ω/J) e_ω`` [rad/s²], shape (3,)."""
    e_R = 0.5 * vee(R_des.T @ R - R.T @ R_des)  # noqa: N806
    if zero_yaw_error:
        e_R[2] = 0.0
    e_w = omega_b - R.T @ R_des @ omega_des_b
    return -(attitude_gain / inertia) * e_R - (rate_gain / inertia) * e_w


class Allocator:
    """Rotor speeds from angular acceleration and thrust: ``ω² = A⁺ [J α; T]``, clipped."""

    def __init__(self, vp: VehicleParams) -> None:
        A = allocation_matrix(vp)  # noqa: N806
        self.pinv = A.T @ np.linalg.inv(A @ A.T)
        self.inertia = np.asarray(vp.inertia_kgm2, dtype=np.float64)
        self.w_max_sq = vp.max_rotor_speed_radps**2

    def rotor_speeds(self, alpha: FloatArray, thrust_n: float) -> FloatArray:
        """Rotor speeds [rad/s], shape (n_rotors,)."""
        w2 = self.pinv @ np.concatenate([self.inertia * alpha, [thrust_n]])
        return np.sqrt(np.clip(w2, 0.0, self.w_max_sq))


def attitude_matrix(q_wb: FloatArray) -> FloatArray:
    """``R_wb`` of the controller's attitude input."""
    return rotmat(q_wb)
