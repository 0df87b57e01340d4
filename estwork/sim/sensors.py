"""Sensors sampled from the true flight: the 2014 hector IMU and the delayed pose sensor.

IMU (per sample ``k`` closing the interval ``[t_{k−1}, t_k]``): the specific force
``f_b = R_kᵀ ((v_k − v_{k−1})/dt − g_w)`` and the rate ``Log(q_{k−1}ᵀ q_k)/dt``
(as the hector plugin differences velocity and attitude), plus the error
``offset + drift + N(0, σ²)`` with the hector drift
``drift ← drift − dt (f drift + N(0, √(2f) σ_drift))``.  The orientation output is
the true attitude tilted by the accelerometer error (the pseudo-AHRS that made the
seed's 9-state filter viable).

Pose: the sensor frame ``p_ws = p + R p_bs``, ``q_ws = q ⊗ q_bs`` with white noise
(``q ⊗ Exp(δθ)``), stamped at capture and delivered ``delay_s`` later.
"""

from __future__ import annotations

import numpy as np

from estwork.conventions import (
    canonical_quat_batch,
    quat_exp_batch,
    quat_multiply_batch,
    relative_rotvec_batch,
    rotate_batch,
    rpy_to_quat_batch,
)
from estwork.sim.params import ImuParams, PoseSensorParams
from estwork.typing import FloatArray

__all__ = [
    "first_order_recursion",
    "hector_drift",
    "imu_samples",
    "pose_samples",
    "sensor_rotation",
    "tilt_between",
]


def hector_drift(n: int, dt_s: float, sigma: float, freq_hz: float, rng: np.random.Generator) -> FloatArray:
    """The hector first-order drift process, 3 axes, starting at zero, shape (n, 3)."""
    if sigma == 0.0 or freq_hz == 0.0:
        return np.zeros((n, 3))
    kick = -dt_s * rng.normal(0.0, np.sqrt(2.0 * freq_hz) * sigma, (n, 3))
    return first_order_recursion(kick, 1.0 - dt_s * freq_hz)


def first_order_recursion(x: FloatArray, decay: float) -> FloatArray:
    """``y_k = x_k + decay · y_{k−1}`` down the rows, from ``y_{−1} = 0``, shape of ``x`` (N, M).

    The same numbers, bit for bit, as ``scipy.signal.lfilter([1], [1, -decay], x, axis=0)``
    (whose transposed direct form computes ``1·x_k + decay·y_{k−1}`` in this order), without
    importing ``scipy.signal`` (over a second of a cold start).  A loop over Python floats:
    a few milliseconds for the 7 000 samples of a 70 s flight.
    """
    x = np.asarray(x, dtype=np.float64)
    columns = x.T.tolist()
    for column in columns:
        y = 0.0
        for k, x_k in enumerate(column):
            y = x_k + decay * y
            column[k] = y
    return np.ascontiguousarray(np.array(columns, dtype=np.float64).T.reshape(x.shape))


def tilt_between(a_b: FloatArray, b_b: FloatArray) -> FloatArray:
    """Smallest rotations taking directions ``a`` onto ``b`` (rows), as quaternions (N, 4)."""
    a = a_b / np.linalg.norm(a_b, axis=1, keepdims=True)
    b = b_b / np.linalg.norm(b_b, axis=1, keepdims=True)
    axis = np.cross(a, b)
    s = np.linalg.norm(axis, axis=1)
    c = np.sum(a * b, axis=1)
    angle = np.arctan2(s, c)
    rotvec = np.where(s[:, None] > 1e-15, axis / np.maximum(s, 1e-300)[:, None] * angle[:, None], 0.0)
    return quat_exp_batch(rotvec)


def imu_samples(
    p: ImuParams,
    v_w: FloatArray,
    q_wb: FloatArray,
    dt_s: float,
    g_w: FloatArray,
    rng: np.random.Generator,
    *,
    n_draw: int | None = None,
) -> dict[str, FloatArray]:
    """IMU samples for ticks 1…N from true states at ticks 0…N.

    Args:
        p: IMU parameters.
        v_w: True velocities [m/s], shape (N + 1, 3).
        q_wb: True attitudes, shape (N + 1, 4).
        dt_s: Sample period [s].
        g_w: Gravity [m/s²], shape (3,).
        rng: Noise generator.
        n_draw: Draw the errors of this many samples (≥ N) and keep the first N: the first N
            samples of a longer flight (one cut short) with the errors they had in it.

    Returns:
        ``f_b``, ``omega_b`` (measured, shape (N, 3)), ``q_ahrs`` (N, 4), and the error
        parts ``accel_bias``, ``gyro_bias`` (offset + drift, (N, 3)).
    """
    n = len(v_w) - 1
    m = n if n_draw is None else max(n_draw, n)
    a_mean = (v_w[1:] - v_w[:-1]) / dt_s
    f_true = rotate_batch(q_wb[1:], a_mean - g_w, inverse=True)
    w_true = relative_rotvec_batch(q_wb[:-1], q_wb[1:]) / dt_s
    b_a = (
        np.asarray(p.accel_offset_mps2)
        + hector_drift(m, dt_s, p.accel_drift_mps2, p.accel_drift_frequency_hz, rng)[:n]
    )
    b_g = (
        np.asarray(p.gyro_offset_radps)
        + hector_drift(m, dt_s, p.gyro_drift_radps, p.gyro_drift_frequency_hz, rng)[:n]
    )
    f_meas = f_true + b_a + rng.normal(0.0, p.accel_noise_std_mps2, (m, 3))[:n]
    w_meas = w_true + b_g + rng.normal(0.0, p.gyro_noise_std_radps, (m, 3))[:n]
    # the AHRS takes the measured specific force for "up": its attitude is tilted by the error
    q_ahrs = canonical_quat_batch(quat_multiply_batch(q_wb[1:], tilt_between(f_meas, f_true)))
    return {"f_b": f_meas, "omega_b": w_meas, "q_ahrs": q_ahrs, "accel_bias": b_a, "gyro_bias": b_g}


def pose_samples(
    p: PoseSensorParams,
    p_wb: FloatArray,
    q_wb: FloatArray,
    rng: np.random.Generator,
    *,
    n_draw: int | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Noisy sensor-frame poses of the given body poses: ``(p_ws (N, 3), q_ws (N, 4))``.

    ``n_draw`` (≥ N): the noise of that many poses is drawn and the first N kept, as
    :func:`imu_samples` does.
    """
    q_bs = sensor_rotation(p)
    n = len(p_wb)
    m = n if n_draw is None else max(n_draw, n)
    p_ws = p_wb + rotate_batch(q_wb, np.tile(p.p_bs_m, (n, 1)))
    q_ws = quat_multiply_batch(q_wb, np.tile(q_bs, (n, 1)))
    p_meas = p_ws + rng.normal(0.0, p.position_std_m, (m, 3))[:n]
    q_meas = quat_multiply_batch(q_ws, quat_exp_batch(rng.normal(0.0, p.orientation_std_rad, (m, 3))[:n]))
    return p_meas, q_meas


def sensor_rotation(p: PoseSensorParams) -> FloatArray:
    """``q_bs`` of the mount's roll-pitch-yaw."""
    return rpy_to_quat_batch(p.rpy_bs_rad)
