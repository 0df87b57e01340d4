"""The attitude loop's IMU prefilter and the closed loop's IMU sample evaluated with numpy.

The numpy formulation of :class:`estwork.control.imu_attitude.ImuAttitude` and of the closed
loop's ``_imu_sample``, as they were before their steps were compiled; tests compare the
compiled ones with these bit for bit.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from estwork.control.imu_attitude import ImuAttitudeParams
from estwork.conventions import (
    quat_conjugate_single,
    quat_exp_single,
    quat_log_single,
    quat_multiply_single,
    quat_to_rotmat_single,
)
from estwork.typing import FloatArray

__all__ = ["NumpyImuAttitude", "numpy_imu_sample"]


class NumpyImuAttitude:
    """Attitude ``q_wb`` and rates ``ω_b`` for the attitude loop from IMU samples."""

    def __init__(self, params: ImuAttitudeParams) -> None:
        self.p = params
        self.q_wb = np.array([0.0, 0.0, 0.0, 1.0])
        self.b_g = np.zeros(3)
        self.omega_b = np.zeros(3)
        self._started = False

    def update(self, omega_m_b: FloatArray, q_ahrs_wb: FloatArray, dt_s: float) -> None:
        """Take one IMU sample.

        Args:
            omega_m_b: Measured rates [rad/s], shape (3,).
            q_ahrs_wb: The IMU's orientation output (x, y, z, w).
            dt_s: Sample period [s].
        """
        p = self.p
        if p.attitude_gain_per_s == 0.0:
            self.q_wb = np.asarray(q_ahrs_wb, dtype=np.float64)
            rate = np.asarray(omega_m_b, dtype=np.float64)
        elif not self._started:
            self.q_wb = np.asarray(q_ahrs_wb, dtype=np.float64).copy()
            rate = np.asarray(omega_m_b, dtype=np.float64)
        else:
            rate = omega_m_b - self.b_g
            q = quat_multiply_single(self.q_wb, quat_exp_single(rate * dt_s))  # q ← q ⊗ Exp((ω_m − b̂) dt)
            # e = Log(q⁻¹ ⊗ q_ahrs)
            e = quat_log_single(quat_multiply_single(quat_conjugate_single(q), q_ahrs_wb))
            q = quat_multiply_single(q, quat_exp_single(p.attitude_gain_per_s * dt_s * e))
            self.q_wb = q / np.linalg.norm(q)
            self.b_g = self.b_g - p.bias_gain_per_s2 * dt_s * e  # b̂ ← b̂ − k_b dt e
        if p.rate_cutoff_hz > 0.0 and self._started:
            a = 1.0 - math.exp(-2.0 * math.pi * p.rate_cutoff_hz * dt_s)
            self.omega_b = self.omega_b + a * (rate - self.omega_b)  # y ← y + a (x − y)
        else:
            self.omega_b = np.array(rate, dtype=np.float64)
        self._started = True


def numpy_imu_sample(
    s_prev: FloatArray, s: FloatArray, j: int, err: Any, dt_s: float, g_w: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Measured ``(ω_b, f_b, q_ahrs)`` of the period from ``s_prev`` to ``s`` (error row ``j``)."""
    q_prev, q = s_prev[6:10], s[6:10]
    f_true = quat_to_rotmat_single(q).T @ ((s[3:6] - s_prev[3:6]) / dt_s - g_w)  # f_b = Rᵀ (Δv/dt − g)
    # ω_b = Log(q_{k−1}⁻¹ q_k) / dt
    w_true = quat_log_single(quat_multiply_single(quat_conjugate_single(q_prev), q)) / dt_s
    f_meas = f_true + err.b_a[j] + err.n_a[j]
    w_meas = w_true + err.b_g[j] + err.n_g[j]
    q_ahrs = quat_multiply_single(q, _tilt(f_meas, f_true))
    return w_meas, f_meas, q_ahrs if q_ahrs[3] >= 0 else -q_ahrs


def _tilt(a_b: FloatArray, b_b: FloatArray) -> FloatArray:
    """The smallest rotation taking direction ``a`` onto ``b`` (one row of ``tilt_between``)."""
    a = a_b / math.sqrt(a_b @ a_b)
    b = b_b / math.sqrt(b_b @ b_b)
    axis = np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])
    s = math.sqrt(axis @ axis)
    if s <= 1e-15:
        return np.array([0.0, 0.0, 0.0, 1.0])
    half = 0.5 * math.atan2(s, float(a @ b))
    return np.append(axis * (math.sin(half) / s), math.cos(half))
