"""Initial state and covariance of a replay: from the tuning, the truth, or the data."""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation, Slerp

from estwork.conventions import (
    canonical_quat_batch,
    quat_conjugate_single,
    quat_multiply_single,
    quat_to_rotmat_single,
)
from estwork.errors import DataError, FilterError
from estwork.filters.base import Filter
from estwork.filters.common import sensor_extrinsics
from estwork.filters.tuning import Tuning
from estwork.io.log import Log
from estwork.typing import FloatArray

__all__ = ["DEFAULT_P0_VAR", "initial_covariance", "initial_state", "truth_at"]

DEFAULT_P0_VAR = {"p": 1e-4, "v": 1e-2, "q": 1e-3, "th": 1e-3, "ba": 1e-2, "bg": 1e-4, "l": 1e-4}
"""Default initial variances per block [m², (m/s)², rad², (m/s²)², (rad/s)², m²]."""


def truth_at(truth: pd.DataFrame, t_ns: np.ndarray) -> dict[str, np.ndarray]:
    """Truth interpolated at stamps inside its span (p, v linear; q slerp; the rest linear).

    Args:
        truth: Truth frame.
        t_ns: Stamps [ns], shape (N,).

    Returns:
        ``mask`` (which stamps lie inside the truth span) and arrays for ``p``, ``v``, ``q``
        and, when present, ``ba``, ``bg``, each with one row per stamp inside the span.
    """
    tt = truth.index.to_numpy()
    t = np.asarray(t_ns, dtype=np.int64)
    mask = (t >= tt[0]) & (t <= tt[-1])
    ts = (t[mask] - tt[0]) * 1e-9
    base = (tt - tt[0]) * 1e-9
    out: dict[str, np.ndarray] = {"mask": mask}

    def lin(cols: list[str]) -> np.ndarray:
        return np.column_stack([np.interp(ts, base, truth[c].to_numpy()) for c in cols])

    out["p"] = lin(["px", "py", "pz"])
    out["v"] = lin(["vx", "vy", "vz"])
    rot = Rotation.from_quat(truth[["qx", "qy", "qz", "qw"]].to_numpy())
    out["q"] = canonical_quat_batch(Slerp(base, rot)(ts).as_quat()) if len(ts) else np.empty((0, 4))
    if {"bax", "bay", "baz"} <= set(truth.columns):
        out["ba"] = lin(["bax", "bay", "baz"])
    if {"bgx", "bgy", "bgz"} <= set(truth.columns):
        out["bg"] = lin(["bgx", "bgy", "bgz"])
    return out


def _compose(filt: Filter, parts: dict[str, FloatArray]) -> FloatArray:
    names = filt.state_names
    x = np.zeros(len(names))
    blocks = {"p": "p", "v": "v", "q": "q", "ba": "ba", "bg": "bg", "l": "l"}
    index = 0
    while index < len(names):
        n = names[index]
        key = {"p": "p", "v": "v", "q": "q", "b": "ba" if n.startswith("ba") else "bg", "l": "l"}[n[0]]
        size = 4 if key == "q" else 3
        value = parts.get(blocks[key])
        if value is not None:
            x[index : index + size] = value
        elif key == "q":
            x[index : index + 4] = (0.0, 0.0, 0.0, 1.0)
        index += size
    return x


def _accel_alignment(f_b: FloatArray) -> FloatArray:
    """Roll and pitch from a mean specific force (yaw zero): R_wb maps f_b onto +z."""
    f = f_b / np.linalg.norm(f_b)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(f, z)
    s, c = np.linalg.norm(axis), float(f @ z)
    if s < 1e-12:
        return np.array([0.0, 0.0, 0.0, 1.0]) if c > 0 else np.array([1.0, 0.0, 0.0, 0.0])
    return canonical_quat_batch(Rotation.from_rotvec(axis / s * np.arctan2(s, c)).as_quat())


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
        return x0
    mode = mode or "data"
    p_bs, q_bs = sensor_extrinsics(tuning)
    parts: dict[str, FloatArray] = {"l": p_bs}
    if mode == "truth":
        if log.truth is None or not len(log.truth):
            msg = "--init truth needs ground truth in the log or from --truth; use --init data"
            raise DataError(msg)
        tr = truth_at(log.truth, np.array([t0_ns]))
        if not tr["mask"][0]:
            t_first = int(log.truth.index[0])
            if t_first - t0_ns > 5_000_000_000:
                msg = (
                    f"truth starts at t_ns {t_first}, {(t_first - t0_ns) * 1e-9:.1f} s after the first "
                    "IMU sample; use --init data"
                )
                raise DataError(msg)
            tr = truth_at(log.truth, np.array([t_first]))
        parts |= {k: v[0] for k, v in tr.items() if k != "mask"}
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
    parts["q"] = canonical_quat_batch(q_wb)
    if len(log.pose):
        p_ws = log.pose[["px", "py", "pz"]].to_numpy()[0]
        parts["p"] = p_ws - quat_to_rotmat_single(parts["q"]) @ p_bs
    parts["v"] = np.zeros(3)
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
    key = {"p": "p", "v": "v", "t": "th", "l": "l"}
    var = [DEFAULT_P0_VAR[key.get(c[0], "ba" if c.startswith("ba") else "bg")] for c in filt.cov_names]
    return np.diag(var)
