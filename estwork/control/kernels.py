"""The controllers' compiled steps: backstepping (position, geometric attitude, allocation), IMU prefilter.

:func:`backstepping_step` is one :meth:`BacksteppingController.command
<estwork.control.backstepping.BacksteppingController.command>` and :func:`imu_attitude_step` one
:meth:`ImuAttitude.update <estwork.control.imu_attitude.ImuAttitude.update>`, on plain arrays,
with the floats of their numpy formulation bit for bit (:mod:`estwork.control.numpy_order`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from estwork.control.numpy_order import (
    clip,
    dot,
    matmul3_into,
    matvec3,
    matvec4,
    qconj_into,
    qexp_into,
    qlog_into,
    qmul_into,
    rotmat_into,
)
from estwork.typing import FloatArray

__all__ = ["GAIN_LAYOUT", "backstepping_step", "imu_attitude_step", "pack_gains"]

GAIN_LAYOUT = (
    "u_e(3) u_edot(3) u_chi(3) c(3) lambda(3) attitude_gain(3) angular_rate_gain(3) "
    "mass_kg gravity_mps2 max_tilt_rad yaw_gain"
)
"""The entries of the gain vector :func:`backstepping_step` reads, shape (25,)."""


def pack_gains(
    c: FloatArray,
    c_dot: FloatArray,
    lam: FloatArray,
    attitude_gain: FloatArray,
    rate_gain: FloatArray,
    mass_kg: float,
    gravity_mps2: float,
    max_tilt_rad: float,
    yaw_gain: float,
) -> FloatArray:
    """The gain vector of :func:`backstepping_step` (:data:`GAIN_LAYOUT`), shape (25,).

    Args:
        c: Position error gains ``c_x, c_y, c_z``, shape (3,).
        c_dot: Speed error gains ``c_ẋ, c_ẏ, c_ż``, shape (3,).
        lam: Integral gains ``λ_x, λ_y, λ_z``, shape (3,).
        attitude_gain: ``K_R`` (divided by the inertia in the step), shape (3,).
        rate_gain: ``K_ω``, shape (3,).
        mass_kg: Vehicle mass [kg].
        gravity_mps2: |g| [m/s²].
        max_tilt_rad: Largest commanded roll and pitch [rad].
        yaw_gain: Yaw error to yaw-rate gain [1/s].
    """
    u_e = 1 - c * c + lam  # u = (1 − c² + λ) e + (c + c_ḋ) ė − c λ χ
    scalars = [mass_kg, gravity_mps2, max_tilt_rad, yaw_gain]
    vectors = [u_e, c + c_dot, c * lam, c, lam, attitude_gain, rate_gain]
    return np.concatenate([*vectors, scalars]).astype(np.float64)


@njit(cache=True)
def backstepping_step(
    p_wb: FloatArray,
    v_wb: FloatArray,
    q_wb: FloatArray,
    omega_b: FloatArray,
    p_ref_w: FloatArray,
    v_ref_w: FloatArray,
    yaw_ref_rad: float,
    dt_s: float,
    chi: FloatArray,
    gains: FloatArray,
    pinv: FloatArray,
    inertia: FloatArray,
    w_max_sq: float,
    rotor_speeds_radps: FloatArray,
) -> tuple[float, float, float, float]:  # pragma: no cover - compiled
    """One control period of the backstepping controller.

    Args:
        p_wb: Position [m], shape (3,).
        v_wb: Velocity in the world [m/s], shape (3,).
        q_wb: Attitude (x, y, z, w).
        omega_b: Body rates [rad/s], shape (3,).
        p_ref_w: Reference position [m], shape (3,).
        v_ref_w: Reference velocity [m/s], shape (3,).
        yaw_ref_rad: Reference yaw [rad].
        dt_s: Control period [s].
        chi: Position error integrals ``χ`` [m s], shape (3,); advanced in place.
        gains: :data:`GAIN_LAYOUT`, shape (25,).
        pinv: Allocation pseudo-inverse ``A⁺``, C-ordered, shape (n_rotors, 4).
        inertia: Diagonal of the inertia [kg m²], shape (3,).
        w_max_sq: Largest ω² [rad²/s²].
        rotor_speeds_radps: Output rotor speeds [rad/s], shape (n_rotors,).

    Returns:
        ``(thrust_n, roll_rad, pitch_rad, yaw_rate_radps)`` commanded.
    """
    u = np.empty(3)
    for i in range(3):
        e = p_ref_w[i] - p_wb[i]  # e_i = i_d − i
        chi[i] += e * dt_s  # χ_i = ∫ e_i
        e_dot = gains[9 + i] * e + v_ref_w[i] + gains[12 + i] * chi[i] - v_wb[i]  # e_i̇ = c e + i̇_d + λ χ − i̇
        u[i] = gains[i] * e + gains[3 + i] * e_dot - gains[6 + i] * chi[i]
    m, grav, max_tilt, yaw_gain = gains[21], gains[22], gains[23], gains[24]
    R = np.empty((3, 3))  # noqa: N806
    rotmat_into(q_wb, R)
    yaw = math.atan2(R[1, 0], R[0, 0])
    roll = math.atan2(R[2, 1], R[2, 2])
    pitch = math.asin(clip(-R[2, 0], -1.0, 1.0))
    tilt = math.cos(roll) * math.cos(pitch)
    if tilt < 0.5:  # noqa: PLR1730  # Python's max(tilt, 0.5), NaN and -0.0 as it treats them
        tilt = 0.5
    thrust = m / tilt * (grav + u[2])  # T = m/(cos φ cos θ) · [g + …]
    if thrust < 0.0:  # noqa: PLR1730
        thrust = 0.0
    cy, sy = math.cos(yaw), math.sin(yaw)
    ux, uy = cy * u[0] + sy * u[1], -sy * u[0] + cy * u[1]  # world x/y terms in the yaw frame
    scale = m / (1e-6 if thrust < 1e-6 else thrust)
    pitch_d = clip(scale * ux, -max_tilt, max_tilt)
    roll_d = clip(-scale * uy, -max_tilt, max_tilt)
    yaw_err = (yaw_ref_rad - yaw + math.pi) % (2 * math.pi) - math.pi
    yaw_rate = yaw_gain * yaw_err
    # R_des = Rz(yaw) Rx(roll) Ry(pitch)
    r_z = np.zeros((3, 3))
    r_z[0, 0], r_z[0, 1], r_z[1, 0], r_z[1, 1], r_z[2, 2] = cy, -sy, sy, cy, 1.0
    cr, sr = math.cos(roll_d), math.sin(roll_d)
    r_x = np.zeros((3, 3))
    r_x[0, 0], r_x[1, 1], r_x[1, 2], r_x[2, 1], r_x[2, 2] = 1.0, cr, -sr, sr, cr
    cp, sp = math.cos(pitch_d), math.sin(pitch_d)
    r_y = np.zeros((3, 3))
    r_y[0, 0], r_y[0, 2], r_y[1, 1], r_y[2, 0], r_y[2, 2] = cp, sp, 1.0, -sp, cp
    r_zx = np.empty((3, 3))
    matmul3_into(r_z, r_x, r_zx, False)
    R_des = np.empty((3, 3))  # noqa: N806
    matmul3_into(r_zx, r_y, R_des, False)
    # e_R = ½ vee(R_desᵀ R − Rᵀ R_des), yaw component zeroed; e_ω = ω − Rᵀ R_des ω_des
    m1 = np.empty((3, 3))
    matmul3_into(R_des, R, m1, True)
    m2 = np.empty((3, 3))
    matmul3_into(R, R_des, m2, True)
    e_r0 = 0.5 * (m1[2, 1] - m2[2, 1])
    e_r1 = 0.5 * (m1[0, 2] - m2[0, 2])
    w2 = np.empty(4)
    for i in range(3):
        e_r = e_r0 if i == 0 else (e_r1 if i == 1 else 0.0)
        e_w = omega_b[i] - matvec3(m2, 0.0, 0.0, yaw_rate, i)
        j = inertia[i]
        alpha = -(gains[15 + i] / j) * e_r - (gains[18 + i] / j) * e_w  # α = −(K_R/J) e_R − (K_ω/J) e_ω
        w2[i] = j * alpha
    w2[3] = thrust
    for i in range(rotor_speeds_radps.shape[0]):  # ω² = A⁺ [J α; T], clipped to [0, ω_max²]
        rotor_speeds_radps[i] = math.sqrt(clip(matvec4(pinv, w2, i), 0.0, w_max_sq))
    return thrust, roll_d, pitch_d, yaw_rate


@njit(cache=True)
def imu_attitude_step(
    omega_m_b: FloatArray,
    q_ahrs_wb: FloatArray,
    dt_s: float,
    params: FloatArray,
    started: bool,
    q_wb: FloatArray,
    b_g: FloatArray,
    omega_b: FloatArray,
) -> None:  # pragma: no cover - compiled
    """One IMU sample into the attitude loop's complementary filter, in place.

    Args:
        omega_m_b: Measured rates [rad/s], shape (3,).
        q_ahrs_wb: The IMU's orientation output (x, y, z, w).
        dt_s: Sample period [s].
        params: ``k_q`` [1/s], ``k_b`` [1/s²], ``rate_cutoff_hz``, shape (3,).
        started: Whether a sample came before.
        q_wb: Attitude estimate (x, y, z, w); replaced.
        b_g: Gyro offset estimate [rad/s], shape (3,); replaced.
        omega_b: Rates for the damping term [rad/s], shape (3,); replaced.
    """
    k_q, k_b, cutoff_hz = params[0], params[1], params[2]
    rate = np.empty(3)
    if k_q == 0.0 or not started:
        q_wb[:] = q_ahrs_wb
        rate[:] = omega_m_b
    else:
        for i in range(3):
            rate[i] = omega_m_b[i] - b_g[i]
        step, q, q_inv, r = np.empty(4), np.empty(4), np.empty(4), np.empty(4)
        qexp_into(rate * dt_s, step)
        qmul_into(q_wb, step, q)  # q ← q ⊗ Exp((ω_m − b̂) dt)
        qconj_into(q, q_inv)
        qmul_into(q_inv, q_ahrs_wb, r)
        e = np.empty(3)
        qlog_into(r, e)  # e = Log(q⁻¹ ⊗ q_ahrs)
        qexp_into(k_q * dt_s * e, step)
        qmul_into(q, step, r)
        norm = math.sqrt(dot(r, r))
        for i in range(4):
            q_wb[i] = r[i] / norm
        for i in range(3):
            b_g[i] = b_g[i] - k_b * dt_s * e[i]  # b̂ ← b̂ − k_b dt e
    if cutoff_hz > 0.0 and started:
        a = 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * dt_s)
        for i in range(3):
            omega_b[i] = omega_b[i] + a * (rate[i] - omega_b[i])  # y ← y + a (x − y)
    else:
        omega_b[:] = rate
