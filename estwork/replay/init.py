"""Initial state and covariance of a replay: from the tuning, the truth, or the data."""

from __future__ import annotations

import numpy as np

from estwork.conventions import (
    canonical_quat_batch,
    quat_conjugate_single,
    quat_exp_batch,
    quat_multiply_single,
    quat_to_rotmat_single,
)
from estwork.errors import DataError, FilterError
from estwork.filters.base import Filter
from estwork.filters.common import sensor_extrinsics
from estwork.filters.layout import (
    ACCEL_BIAS,
    ATTITUDE,
    GYRO_BIAS,
    LEVER_ARM,
    POSITION,
    VELOCITY,
)
from estwork.filters.tuning import Tuning
from estwork.io.log import Log
from estwork.io.truth import TruthAtStamps, associate_truth
from estwork.typing import FloatArray

__all__ = ["DEFAULT_P0_VAR", "initial_covariance", "initial_size_mismatch", "initial_state"]

DEFAULT_P0_VAR = {
    POSITION: 1e-4,
    VELOCITY: 1e-2,
    ATTITUDE: 1e-3,
    ACCEL_BIAS: 1e-2,
    GYRO_BIAS: 1e-4,
    LEVER_ARM: 1e-4,
}
"""Default initial variances per block [m², (m/s)², rad², (m/s²)², (rad/s)², m²]."""

_IDENTITY_XYZW = np.array([0.0, 0.0, 0.0, 1.0])


def _compose(filt: Filter, parts: dict[str, FloatArray]) -> FloatArray:
    """``x0`` from values per block; blocks without a value are zero (identity attitude)."""
    x = np.zeros(len(filt.state_names))
    for block, rows in filt.blocks.items():
        value = parts.get(block)
        if value is not None:
            x[rows] = value
        elif block == ATTITUDE:
            x[rows] = _IDENTITY_XYZW
    return x


def _truth_parts(truth: TruthAtStamps) -> dict[str, FloatArray]:
    parts = {POSITION: truth.p_wb[0], VELOCITY: truth.v_wb[0], ATTITUDE: truth.q_wb[0]}
    if truth.b_a is not None:
        parts[ACCEL_BIAS] = truth.b_a[0]
    if truth.b_g is not None:
        parts[GYRO_BIAS] = truth.b_g[0]
    return parts


def _accel_alignment(f_b: FloatArray) -> FloatArray:
    """Roll and pitch from a mean specific force (yaw zero): R_wb maps f_b onto +z."""
    f = f_b / np.linalg.norm(f_b)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(f, z)
    s, c = np.linalg.norm(axis), float(f @ z)
    if s < 1e-12:
        return np.array([0.0, 0.0, 0.0, 1.0]) if c > 0 else np.array([1.0, 0.0, 0.0, 0.0])
    return quat_exp_batch(axis / s * np.arctan2(s, c))


def initial_state(filt: Filter, log: Log, tuning: Tuning, mode: str | None, t0_ns: int) -> FloatArray:
    """``x0`` in the filter's layout.

    Args:
        filt: The filter.
        log: The log (truth, IMU and pose for ``data``).
        tuning: Its ``initial.x0`` is used when ``mode`` is None and it is set.
        mode: ``truth`` (the first truth sample, interpolated at ``t0_ns``), ``data``
            (position from the first measurement, zero velocity, attitude from the IMU
            orientation, the first pose or the accelerometer) or None.
        t0_ns: Start time.

    Raises:
        FilterError: ``x0`` of the wrong size, or an unknown mode.
        DataError: ``truth`` without truth covering ``t0_ns``.
    """
    if mode is None and tuning.initial.x0:
        x0 = np.asarray(tuning.initial.x0, dtype=np.float64)
        if len(x0) != len(filt.state_names):
            msg = (
                f"tuning x0 has {len(x0)} values; filter {filt.name!r} needs {len(filt.state_names)}: "
                f"{list(filt.state_names)}"
            )
            raise FilterError(msg)
        if not np.isfinite(x0).all():
            bad = [filt.state_names[i] for i in np.flatnonzero(~np.isfinite(x0))]
            msg = f"the tuning's [initial] x0 holds non-finite values at {bad}; give numbers"
            raise FilterError(msg)
        att = filt.blocks.get(ATTITUDE)
        if att is not None and len(filt.state_names[att]) == 4:
            norm = float(np.linalg.norm(x0[att]))
            if abs(norm - 1.0) > 1e-3:
                names = ", ".join(filt.state_names[att])
                msg = (
                    f"the tuning's [initial] x0 attitude quaternion ({names}) = {x0[att].tolist()} has norm "
                    f"{norm:.6g}; give a unit quaternion (x, y, z, w order)"
                )
                raise FilterError(msg)
        return x0
    mode = mode or "data"
    p_bs, q_bs = sensor_extrinsics(tuning)
    parts: dict[str, FloatArray] = {LEVER_ARM: p_bs}
    if mode == "truth":
        if log.truth is None or not len(log.truth):
            msg = "--init truth needs ground truth in the log or from --truth; use --init data"
            raise DataError(msg)
        tr = associate_truth(log.truth, np.array([t0_ns], dtype=np.int64))
        if not tr.mask[0]:
            t_first = int(log.truth.index[0])
            if t_first - t0_ns > 5_000_000_000:
                msg = (
                    f"truth starts at t_ns {t_first}, {(t_first - t0_ns) * 1e-9:.1f} s after the first "
                    "IMU sample; use --init data"
                )
                raise DataError(msg)
            tr = associate_truth(log.truth, np.array([t_first], dtype=np.int64))
        parts |= _truth_parts(tr)
        return _compose(filt, parts)
    if mode != "data":
        msg = f"Unknown --init {mode!r}; choose truth or data."
        raise FilterError(msg)
    imu = log.imu
    k = int(np.searchsorted(imu.index.to_numpy(), t0_ns))
    if log.has_orientation:
        q_wb = imu[["qx", "qy", "qz", "qw"]].to_numpy()[k]
    elif log.pose_has_orientation and len(log.pose):
        q_ws = log.pose[["qx", "qy", "qz", "qw"]].to_numpy()[0]
        q_wb = quat_multiply_single(q_ws, quat_conjugate_single(q_bs))
    else:
        window = imu[["ax", "ay", "az"]].to_numpy()[k : k + 200]
        q_wb = _accel_alignment(window.mean(axis=0))
    parts[ATTITUDE] = canonical_quat_batch(q_wb)
    if len(log.pose):
        p_ws = log.pose[["px", "py", "pz"]].to_numpy()[0]
        parts[POSITION] = p_ws - quat_to_rotmat_single(parts[ATTITUDE]) @ p_bs
    parts[VELOCITY] = np.zeros(3)
    return _compose(filt, parts)


def initial_covariance(filt: Filter, tuning: Tuning) -> FloatArray:
    """``P0``: the tuning's ``p0_var`` diagonal, else :data:`DEFAULT_P0_VAR` per block."""
    n = len(filt.cov_names)
    if tuning.initial.p0_var:
        if len(tuning.initial.p0_var) != n:
            msg = (
                f"tuning p0_var has {len(tuning.initial.p0_var)} values; filter {filt.name!r} needs {n}: "
                f"{list(filt.cov_names)}"
            )
            raise FilterError(msg)
        return np.diag(np.asarray(tuning.initial.p0_var, dtype=np.float64))
    var = np.zeros(n)
    for block, rows in filt.cov_blocks.items():
        var[rows] = DEFAULT_P0_VAR[block]
    return np.diag(var)


def initial_size_mismatch(filt: Filter, tuning: Tuning) -> tuple[str, int, tuple[str, ...]] | None:
    """The first ``[initial]`` key whose length does not fit ``filt``, or None.

    Returns:
        ``(key, values given, names the filter needs)``: ``x0`` against ``state_names``,
        ``p0_var`` against ``cov_names``; an unset key fits.
    """
    for key, values, names in (
        ("x0", tuning.initial.x0, tuple(filt.state_names)),
        ("p0_var", tuning.initial.p0_var, tuple(filt.cov_names)),
    ):
        if values and len(values) != len(names):
            return key, len(values), names
    return None
