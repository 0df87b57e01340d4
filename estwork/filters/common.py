"""Pieces the built-in filters share: names, noise matrices, square roots, checks."""

from __future__ import annotations

import numpy as np

from estwork.conventions import quat_to_rotmat_single
from estwork.errors import CovarianceError, FilterError, NotInitializedError
from estwork.filters.base import ImuSample, Measurement
from estwork.filters.layout import (
    ACCEL_BIAS,
    ATTITUDE,
    GYRO_BIAS,
    POSITION,
    VELOCITY,
    cov_layout,
    state_layout,
)
from estwork.filters.tuning import Tuning
from estwork.typing import FloatArray

__all__ = [
    "INS_COV",
    "INS_STATE",
    "attitude_input",
    "check_covariance",
    "measurement_R",
    "measurement_extrinsics",
    "psd_sqrt",
    "sensor_extrinsics",
    "step_s",
]

_INS_BLOCKS = (POSITION, VELOCITY, ATTITUDE, ACCEL_BIAS, GYRO_BIAS)
INS_STATE = state_layout(*_INS_BLOCKS)
"""Nominal state of the INS filters: ``[p_wb(3), v_wb(3), q_wb(4), b_a(3), b_g(3)]``."""
INS_COV = cov_layout(*_INS_BLOCKS)
"""Error state of the INS filters: ``[δp(3), δv(3), δθ(3), δb_a(3), δb_g(3)]``."""


def sensor_extrinsics(tuning: Tuning) -> tuple[FloatArray, FloatArray]:
    """``(p_bs [m], q_bs)`` of the tuning (zero / identity where unset)."""
    p_bs = np.array(tuning.lever_arm_m if tuning.lever_arm_m else (0.0, 0.0, 0.0), dtype=np.float64)
    q_bs = np.array(tuning.sensor_rotation_xyzw if tuning.sensor_rotation_xyzw else (0.0, 0.0, 0.0, 1.0))
    return p_bs, q_bs / np.linalg.norm(q_bs)


def measurement_extrinsics(
    z: Measurement, p_bs: FloatArray, q_bs: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """``(p_bs [m], q_bs)`` of the sensor that gave ``z``: its own model's, else the filter's.

    Args:
        z: The measurement (``z.sensor`` set when the log has several pose sensors).
        p_bs: The filter's lever arm (from its tuning) [m], shape (3,).
        q_bs: The filter's sensor rotation (x, y, z, w), shape (4,).

    Returns:
        The lever arm (3,) and rotation (4,) to predict ``z`` with.
    """
    if z.sensor is None:
        return p_bs, q_bs
    return z.sensor.p_bs, z.sensor.q_bs


def measurement_R(z: Measurement, tuning: Tuning, *, with_orientation: bool) -> FloatArray:
    """Measurement covariance: the message's variances when present and allowed, else the noise σ
    of the measurement's sensor (``z.sensor``), else the tuning's; plus the stamp's
    position variance ``z.stamp_var`` when present."""
    m = tuning.measurement
    sensor = z.sensor
    use_message = m.use_message_covariance if sensor is None else sensor.use_message_covariance
    position_std_m = m.position_std_m if sensor is None else sensor.position_std_m
    orientation_std_rad = m.orientation_std_rad if sensor is None else sensor.orientation_std_rad
    k = 6 if with_orientation else 3
    if use_message and z.var is not None and len(z.var) >= k and np.all(np.asarray(z.var[:k]) > 0):
        var = np.asarray(z.var[:k], dtype=np.float64).copy()
    else:
        var = np.array(
            [position_std_m * position_std_m] * 3
            + ([orientation_std_rad * orientation_std_rad] * 3 if with_orientation else []),
            dtype=np.float64,
        )
    if z.stamp_var is not None:
        var[:3] += np.asarray(z.stamp_var, dtype=np.float64)
    return np.diag(var)


def psd_sqrt(P: FloatArray) -> FloatArray:
    """A matrix ``U`` with ``Uᵀ U = P`` (Cholesky, or the symmetric root when P is singular)."""
    try:
        return np.asarray(np.linalg.cholesky(P).T, dtype=np.float64)
    except np.linalg.LinAlgError:
        w, V = np.linalg.eigh((P + P.T) / 2)
        return np.asarray((V * np.sqrt(np.clip(w, 0.0, None))).T, dtype=np.float64)


def attitude_input(imu: ImuSample, name: str) -> FloatArray:
    """``R_wb`` from the IMU's orientation output, for filters that take it as an input."""
    if imu.q_wb is None:
        msg = f"filter {name!r} needs the IMU orientation; this IMU sample has none"
        raise FilterError(msg)
    return quat_to_rotmat_single(imu.q_wb)


def step_s(t_from_ns: int | None, t_to_ns: int, name: str) -> float:
    """``dt_s`` of a predict; refuses to run backwards or before ``initialize``."""
    if t_from_ns is None:
        msg = f"filter {name!r} used before initialize()"
        raise NotInitializedError(msg)
    if t_to_ns < t_from_ns:
        msg = f"filter {name!r} asked to predict backwards from t_ns {t_from_ns} to {t_to_ns}"
        raise FilterError(msg)
    return (t_to_ns - t_from_ns) * 1e-9


def check_covariance(P: FloatArray, name: str, t_ns: int) -> None:
    """Raise :class:`CovarianceError` unless P is finite and positive semi-definite."""
    if not np.all(np.isfinite(P)):
        msg = f"filter {name!r}: covariance is not finite at t_ns {t_ns}"
        raise CovarianceError(msg)
    d = np.diag(P)
    if np.any(d < -1e-12 * max(1.0, float(np.abs(d).max()))):
        msg = f"filter {name!r}: covariance lost positive definiteness at t_ns {t_ns} (negative variance)"
        raise CovarianceError(msg)
