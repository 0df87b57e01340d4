"""Geometric attitude control (the contest VM's ``AttitudeController``).

``e_R = ½ vee(R_desᵀ R − Rᵀ R_des)`` (yaw component zeroed: yaw is rate-controlled),
``e_ω = ω − Rᵀ R_des ω_des``, angular acceleration ``α = −(K_R/J) e_R − (K_ω/J) e_ω``
(gains divided by the inertia, so that tuning does not depend on it), then
``ω² = A⁺ [J α; T]`` with ``A⁺ = Aᵀ (A Aᵀ)⁻¹`` and ω² clipped to the motor range
(:class:`estwork.vehicle.allocation.Allocator`).
"""

from __future__ import annotations

import numpy as np

from estwork.conventions import axis_rotmat_single, quat_to_rotmat_single
from estwork.typing import FloatArray

__all__ = ["angular_acceleration", "attitude_matrix", "desired_rotation", "vee", "yaw_of"]


def vee(M: FloatArray) -> FloatArray:  # noqa: N803
    """The vector of a skew-symmetric matrix, shape (3,)."""
    return np.array([M[2, 1], M[0, 2], M[1, 0]])


def yaw_of(R: FloatArray) -> float:  # noqa: N803
    """Yaw of a rotation matrix (ZYX) [rad]."""
    return float(np.arctan2(R[1, 0], R[0, 0]))


def desired_rotation(roll_rad: float, pitch_rad: float, yaw_rad: float) -> FloatArray:
    """``R_des = Rz(yaw) Rx(roll) Ry(pitch)`` as the RotorS roll-pitch-yawrate-thrust controller."""
    r_z = axis_rotmat_single("z", yaw_rad)
    r_x = axis_rotmat_single("x", roll_rad)
    r_y = axis_rotmat_single("y", pitch_rad)
    return r_z @ r_x @ r_y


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


def attitude_matrix(q_wb: FloatArray) -> FloatArray:
    """``R_wb`` of the controller's attitude input."""
    return quat_to_rotmat_single(q_wb)
