"""Column sets of the canonical schema and the one place where streams are validated."""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np
import pandas as pd

from estwork.conventions import QUAT_COLUMNS
from estwork.errors import DataError, DataWarning, SchemaError
from estwork.typing import FloatColumns

__all__ = [
    "IMU_COLUMNS",
    "IMU_QUAT_COLUMNS",
    "IMU_VAR_COLUMNS",
    "POSE_COLUMNS",
    "POSE_VAR_COLUMNS",
    "QUAT_EXACT_TOL",
    "QUAT_REJECT_TOL",
    "QUAT_RENORM_TOL",
    "TRUTH_COLUMNS",
    "TRUTH_OPTIONAL_COLUMNS",
    "empty_imu",
    "empty_pose",
    "frame_columns",
    "frame_from_block",
    "imu_frame",
    "make_frame",
    "pose_frame",
    "truth_frame",
    "validate_stream",
]

IMU_COLUMNS: tuple[str, ...] = ("t_recv_ns", "wx", "wy", "wz", "ax", "ay", "az")
IMU_QUAT_COLUMNS: tuple[str, ...] = QUAT_COLUMNS
IMU_VAR_COLUMNS: tuple[str, ...] = ("var_wx", "var_wy", "var_wz", "var_ax", "var_ay", "var_az")
"""Per-sample variances of the gyro [rad²/s²] and accelerometer [m²/s⁴] axes, where messages give them."""
POSE_COLUMNS: tuple[str, ...] = ("t_recv_ns", "px", "py", "pz")
POSE_VAR_COLUMNS: tuple[str, ...] = ("var_px", "var_py", "var_pz", "var_rx", "var_ry", "var_rz")
TRUTH_COLUMNS: tuple[str, ...] = ("px", "py", "pz", "vx", "vy", "vz", "qx", "qy", "qz", "qw")
TRUTH_OPTIONAL_COLUMNS: tuple[str, ...] = (
    "wx",
    "wy",
    "wz",
    "bax",
    "bay",
    "baz",
    "bgx",
    "bgy",
    "bgz",
)

QUAT_RENORM_TOL = 1e-6
"""Quaternions whose norm is within this of one are renormalised silently."""
QUAT_REJECT_TOL = 1e-3
"""Quaternions whose norm is further than this from one are rejected."""
QUAT_EXACT_TOL = 1e-15
"""Norm errors up to this (a few ulp) count as unit norm and are left bit for bit."""

_KIND_COLUMNS = {
    "imu": (IMU_COLUMNS, (*IMU_QUAT_COLUMNS, *IMU_VAR_COLUMNS)),
    "pose": (POSE_COLUMNS, (*QUAT_COLUMNS, *POSE_VAR_COLUMNS)),
    "truth": (TRUTH_COLUMNS, TRUTH_OPTIONAL_COLUMNS),
}


def make_frame(t_ns: np.ndarray, columns: dict[str, np.ndarray]) -> pd.DataFrame:
    """Build a stream frame with an int64 ``t_ns`` index.

    Args:
        t_ns: Stamps [ns], shape (N,).
        columns: Column name to values, each shape (N,); ``t_recv_ns`` becomes int64,
            every other column float64.

    Returns:
        The frame, columns in the given order.
    """
    index = pd.Index(np.asarray(t_ns, dtype=np.int64), name="t_ns")
    data = {
        name: np.asarray(values, dtype=np.int64 if name == "t_recv_ns" else np.float64)
        for name, values in columns.items()
    }
    return pd.DataFrame(data, index=index)


def frame_columns(frame: pd.DataFrame, names: Sequence[str]) -> FloatColumns:
    """Columns of a stream frame as float64 arrays, the frame's own data where it is float64.

    A stream's float columns (every one but ``t_recv_ns``) come back as views, without a
    copy (read-only where pandas makes them so); a column of another dtype is converted.

    Args:
        frame: A stream frame, N rows.
        names: The columns, e.g. ``("wx", "wy", "wz")``.

    Returns:
        One array of shape (N,) per name, in the order of ``names``.
    """
    return tuple(frame[c].to_numpy(dtype=np.float64) for c in names)


def frame_from_block(
    t_ns: np.ndarray, t_recv_ns: np.ndarray | None, block: np.ndarray, names: Sequence[str]
) -> pd.DataFrame:
    """Build a stream frame around a float64 block without copying it.

    Args:
        t_ns: Stamps [ns], shape (N,).
        t_recv_ns: Arrival times [ns], shape (N,), or None (truth).
        block: Values, float64, shape (N, len(names)); may be a strided view.
        names: Column names of ``block``.

    Returns:
        The frame: ``t_recv_ns`` first (when given), then ``names``.
    """
    index = pd.Index(np.asarray(t_ns, dtype=np.int64), name="t_ns")
    frame = pd.DataFrame(np.asarray(block, dtype=np.float64), index=index, columns=list(names), copy=False)
    if t_recv_ns is not None:
        frame.insert(0, "t_recv_ns", np.asarray(t_recv_ns, dtype=np.int64))
    return frame


def _xyz(prefix: str, values: np.ndarray) -> dict[str, np.ndarray]:
    return {f"{prefix}{a}": values[:, i] for i, a in enumerate("xyz")}


def _quat(values: np.ndarray) -> dict[str, np.ndarray]:
    return {c: values[:, i] for i, c in enumerate(QUAT_COLUMNS)}


def imu_frame(
    t_ns: np.ndarray,
    t_recv_ns: np.ndarray,
    omega_b: np.ndarray,
    f_b: np.ndarray,
    q_wb: np.ndarray | None = None,
) -> pd.DataFrame:
    """An IMU frame from arrays: rates [rad/s], specific force [m/s²] (N, 3), attitude (N, 4)."""
    cols = {"t_recv_ns": t_recv_ns, **_xyz("w", omega_b), **_xyz("a", f_b)}
    if q_wb is not None:
        cols |= _quat(q_wb)
    return make_frame(t_ns, cols)


def pose_frame(
    t_ns: np.ndarray, t_recv_ns: np.ndarray, p_ws: np.ndarray, q_ws: np.ndarray | None = None
) -> pd.DataFrame:
    """A pose frame from arrays: sensor position [m] (N, 3) and orientation (N, 4)."""
    cols = {"t_recv_ns": t_recv_ns, **_xyz("p", p_ws)}
    if q_ws is not None:
        cols |= _quat(q_ws)
    return make_frame(t_ns, cols)


def truth_frame(
    t_ns: np.ndarray,
    p_wb: np.ndarray,
    v_wb: np.ndarray,
    q_wb: np.ndarray,
    *,
    omega_b: np.ndarray | None = None,
    b_a: np.ndarray | None = None,
    b_g: np.ndarray | None = None,
) -> pd.DataFrame:
    """A truth frame from arrays, each (N, 3) or (N, 4) for the attitude."""
    cols = {**_xyz("p", p_wb), **_xyz("v", v_wb), **_quat(q_wb)}
    for prefix, values in (("w", omega_b), ("ba", b_a), ("bg", b_g)):
        if values is not None:
            cols |= _xyz(prefix, values)
    return make_frame(t_ns, cols)


def empty_imu() -> pd.DataFrame:
    """An IMU frame with no rows."""
    return make_frame(np.empty(0, np.int64), {c: np.empty(0) for c in IMU_COLUMNS})


def empty_pose() -> pd.DataFrame:
    """A pose frame with no rows."""
    return make_frame(np.empty(0, np.int64), {c: np.empty(0) for c in POSE_COLUMNS})


def _positions(mask: np.ndarray, limit: int = 5) -> str:
    idx = np.flatnonzero(mask)
    shown = ", ".join(str(int(i)) for i in idx[:limit])
    more = f" and {len(idx) - limit} more" if len(idx) > limit else ""
    return f"{shown}{more}"


def validate_stream(frame: pd.DataFrame, kind: str, *, where: str, recv_check: bool = True) -> pd.DataFrame:
    """Check one stream against the schema and return it cleaned.

    Checks, in order: required columns and dtypes; strictly increasing ``t_ns``
    (exact duplicate rows are dropped with a warning, conflicting duplicates and
    reversals are errors that give their row positions); finite values; unit
    quaternions (renormalised within :data:`QUAT_RENORM_TOL`, with a warning up
    to :data:`QUAT_REJECT_TOL`, rejected beyond); arrivals before the stamp
    (a warning).

    Args:
        frame: Stream frame indexed by ``t_ns``.
        kind: ``imu``, ``pose`` or ``truth``.
        where: What to name in messages (file and topic or stream).
        recv_check: Whether to warn about ``t_recv_ns < t_ns``.

    Returns:
        The validated frame (a new object when something was repaired).

    Raises:
        SchemaError: A required column is missing or mistyped.
        DataError: Reversed or conflicting duplicate stamps, non-finite values,
            non-unit quaternions.
    """
    required, optional = _KIND_COLUMNS[kind]
    missing = [c for c in required if c not in frame.columns]
    if missing:
        msg = f"{where}: {kind} stream lacks columns {missing}; it has {list(frame.columns)}."
        raise SchemaError(msg)
    if frame.index.name != "t_ns" or frame.index.dtype != np.int64:
        msg = (
            f"{where}: {kind} stream must be indexed by int64 't_ns', "
            f"got {frame.index.name!r} of {frame.index.dtype}."
        )
        raise SchemaError(msg)
    unknown = [c for c in frame.columns if c not in required and c not in optional]
    if unknown:
        msg = f"{where}: {kind} stream has unknown columns {unknown}; allowed: {[*required, *optional]}."
        raise SchemaError(msg)
    if "qw" in frame.columns and not all(c in frame.columns for c in QUAT_COLUMNS):
        msg = f"{where}: {kind} stream has a partial quaternion; need all of {list(QUAT_COLUMNS)}."
        raise SchemaError(msg)
    for col in frame.columns:
        want = np.int64 if col == "t_recv_ns" else np.float64
        if frame[col].dtype != want:
            msg = f"{where}: column {col!r} must be {np.dtype(want)}, got {frame[col].dtype}."
            raise SchemaError(msg)

    t_ns = frame.index.to_numpy()
    if len(t_ns) > 1:
        step = np.diff(t_ns)
        if (step <= 0).any():
            dup = step == 0
            if (step < 0).any():
                rev = np.flatnonzero(step < 0)
                first = int(rev[0]) + 1
                msg = (
                    f"{where}: {kind} stamps go backwards at {len(rev)} row(s), first at row "
                    f"{first} (t_ns {int(t_ns[first])} after {int(t_ns[first - 1])}); rows "
                    f"{_positions(step < 0)} (0-based, previous row). Sort the stream by stamp "
                    "or fix the recording clock."
                )
                raise DataError(msg)
            values = frame.to_numpy(dtype=np.float64, na_value=np.nan)
            same = np.all(
                (values[1:] == values[:-1]) | (np.isnan(values[1:]) & np.isnan(values[:-1])), axis=1
            )
            conflict = dup & ~same
            if conflict.any():
                first = int(np.flatnonzero(conflict)[0]) + 1
                msg = (
                    f"{where}: {int(conflict.sum())} {kind} row(s) repeat a stamp with different "
                    f"values, first at row {first} (t_ns {int(t_ns[first])}). Deduplicate the "
                    "stream or fix the recording clock."
                )
                raise DataError(msg)
            keep = np.concatenate([[True], ~dup])
            warnings.warn(
                f"{where}: dropped {int(dup.sum())} exact duplicate {kind} row(s) at rows "
                f"{_positions(~keep)} (t_ns {int(t_ns[~keep][0])} first).",
                DataWarning,
                stacklevel=2,
            )
            frame = frame.iloc[keep]
            t_ns = frame.index.to_numpy()

    for col in frame.columns:
        if col == "t_recv_ns":
            continue
        column = frame[col].to_numpy()
        finite = np.isfinite(column)
        if not finite.all():
            values = frame.drop(columns=["t_recv_ns"], errors="ignore").to_numpy(dtype=np.float64)
            n_bad = int(np.sum((~np.isfinite(values)).any(axis=1)))  # rows with at least one bad value
            row = int(np.argmin(finite))
            msg = (
                f"{where}: {n_bad} {kind} row(s) hold NaN or Inf, first in column {col!r} at row "
                f"{row} (t_ns {int(t_ns[row])}) = {column[row]}. Remove or repair those rows."
            )
            raise DataError(msg)

    if "qw" in frame.columns:
        qx, qy, qz, qw = (frame[c].to_numpy() for c in QUAT_COLUMNS)
        norm = np.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        err = np.abs(norm - 1.0)
        if (err > QUAT_REJECT_TOL).any():
            row = int(np.argmax(err > QUAT_REJECT_TOL))
            msg = (
                f"{where}: {int((err > QUAT_REJECT_TOL).sum())} {kind} quaternion(s) are not unit "
                f"norm, first at row {row} (t_ns {int(t_ns[row])}, |q| = "
                f"{norm[row]:.6g}). Fix the source or check the column order "
                "(x, y, z, w)."
            )
            raise DataError(msg)
        if (err > QUAT_EXACT_TOL).any():
            if (err > QUAT_RENORM_TOL).any():
                row = int(np.argmax(err > QUAT_RENORM_TOL))
                warnings.warn(
                    f"{where}: renormalised {int((err > QUAT_RENORM_TOL).sum())} {kind} "
                    f"quaternion(s) off unit norm by up to {err.max():.2e}, first at row {row} "
                    f"(t_ns {int(t_ns[row])}).",
                    DataWarning,
                    stacklevel=2,
                )
            fix = err > QUAT_EXACT_TOL
            q = frame[list(QUAT_COLUMNS)].to_numpy()[fix]
            frame = frame.copy()
            frame.loc[fix, list(QUAT_COLUMNS)] = q / np.linalg.norm(q, axis=1, keepdims=True)

    if recv_check and "t_recv_ns" in frame.columns and len(frame):
        early = frame["t_recv_ns"].to_numpy() < t_ns
        if early.any():
            row = int(np.argmax(early))
            lead_ms = float((t_ns - frame["t_recv_ns"].to_numpy()).max()) * 1e-6
            warnings.warn(
                f"{where}: {int(early.sum())} {kind} message(s) arrive before their stamp, first "
                f"at row {row} (t_ns {int(t_ns[row])}), by up to {lead_ms:.3f} ms: the sensor "
                "clock runs ahead of the recorder"
                + (
                    ", or a --pose-time-offset moved it there; check --pose-time-offset."
                    if kind == "pose"
                    else "."
                ),
                DataWarning,
                stacklevel=2,
            )
    if kind == "imu" and len(frame) > 2:
        _warn_gaps(frame.index.to_numpy(), where)
    return frame


IMU_GAP_FACTOR = 20.0
"""An IMU gap longer than this many median sample periods (and :data:`IMU_GAP_MIN_S`) is reported."""
IMU_GAP_MIN_S = 0.1
"""Shortest IMU gap that is reported [s]."""


def _warn_gaps(t_ns: np.ndarray, where: str) -> None:
    """Warn about IMU gaps: across one the filter dead-reckons, with no input at all."""
    dt_ns = np.diff(t_ns)
    median_ns = float(np.median(dt_ns))
    limit_ns = max(IMU_GAP_FACTOR * median_ns, IMU_GAP_MIN_S * 1e9)
    gaps = dt_ns > limit_ns
    if gaps.any():
        worst = int(np.argmax(dt_ns))
        warnings.warn(
            f"{where}: {int(gaps.sum())} IMU gap(s) longer than {limit_ns * 1e-9:.3g} s, the longest "
            f"{dt_ns[worst] * 1e-9:.3g} s after t_ns {int(t_ns[worst])}; estimates across a gap are "
            "extrapolated from one sample.",
            DataWarning,
            stacklevel=3,
        )
