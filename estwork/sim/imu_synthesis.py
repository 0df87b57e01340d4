"""The closed loop's IMU sample, compiled: hector model of one period from two true states.

:func:`imu_sample_into` gives the floats of the numpy formulation in
:mod:`estwork.sim.closed_loop` bit for bit (:mod:`estwork.control.numpy_order`):
``f_b = Rᵀ (Δv/dt − g)``, ``ω_b = Log(q_{k−1}⁻¹ q_k)/dt``, each plus offset, drift and noise,
and the pseudo-AHRS attitude ``q_k ⊗ tilt(f_meas → f_true)``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from estwork.control.numpy_order import dot, matvec3_t, qconj_into, qlog_into, qmul_into, rotmat_into
from estwork.typing import FloatArray

__all__ = ["imu_sample_into"]


@njit(cache=True)
def imu_sample_into(
    s_prev: FloatArray,
    s: FloatArray,
    b_a: FloatArray,
    n_a: FloatArray,
    b_g: FloatArray,
    n_g: FloatArray,
    dt_s: float,
    g_w: FloatArray,
    omega_meas_b: FloatArray,
    f_meas_b: FloatArray,
    q_ahrs_wb: FloatArray,
) -> None:  # pragma: no cover - compiled
    """Measured ``(ω_b, f_b, q_ahrs)`` of the period from ``s_prev`` to ``s``.

    Args:
        s_prev: True state at the period's start (``p v q ω …``), shape (13 + n_rotors,).
        s: True state at its end, same shape.
        b_a: Accelerometer offset + drift [m/s²], shape (3,).
        n_a: Accelerometer white noise [m/s²], shape (3,).
        b_g: Gyro offset + drift [rad/s], shape (3,).
        n_g: Gyro white noise [rad/s], shape (3,).
        dt_s: Sample period [s].
        g_w: Gravity [m/s²], shape (3,).
        omega_meas_b: Output measured rates [rad/s], shape (3,).
        f_meas_b: Output measured specific force [m/s²], shape (3,).
        q_ahrs_wb: Output orientation (x, y, z, w) with ``qw >= 0``.
    """
    R = np.empty((3, 3))  # noqa: N806
    rotmat_into(s[6:10], R)
    x0 = (s[3] - s_prev[3]) / dt_s - g_w[0]
    x1 = (s[4] - s_prev[4]) / dt_s - g_w[1]
    x2 = (s[5] - s_prev[5]) / dt_s - g_w[2]
    f_true = np.empty(3)
    for i in range(3):
        f_true[i] = matvec3_t(R, x0, x1, x2, i)  # f_b = Rᵀ (Δv/dt − g)
    q_inv, r, log = np.empty(4), np.empty(4), np.empty(3)
    qconj_into(s_prev[6:10], q_inv)
    qmul_into(q_inv, s[6:10], r)
    qlog_into(r, log)  # ω_b = Log(q_{k−1}⁻¹ q_k) / dt
    for i in range(3):
        f_meas_b[i] = f_true[i] + b_a[i] + n_a[i]
        omega_meas_b[i] = log[i] / dt_s + b_g[i] + n_g[i]
    # the smallest rotation taking the measured "up" onto the true one
    na = math.sqrt(dot(f_meas_b, f_meas_b))
    nb = math.sqrt(dot(f_true, f_true))
    a, b = f_meas_b / na, f_true / nb
    axis = np.empty(3)
    axis[0] = a[1] * b[2] - a[2] * b[1]
    axis[1] = a[2] * b[0] - a[0] * b[2]
    axis[2] = a[0] * b[1] - a[1] * b[0]
    sin_angle = math.sqrt(dot(axis, axis))
    tilt = np.empty(4)
    if sin_angle <= 1e-15:
        tilt[0], tilt[1], tilt[2], tilt[3] = 0.0, 0.0, 0.0, 1.0
    else:
        half = 0.5 * math.atan2(sin_angle, dot(a, b))
        k = math.sin(half) / sin_angle
        tilt[0], tilt[1], tilt[2], tilt[3] = axis[0] * k, axis[1] * k, axis[2] * k, math.cos(half)
    qmul_into(s[6:10], tilt, q_ahrs_wb)
    if not q_ahrs_wb[3] >= 0:
        for i in range(4):
            q_ahrs_wb[i] = -q_ahrs_wb[i]
