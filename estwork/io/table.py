"""The canonical schema as files: one stream per CSV/Parquet file, or a Log folder.

A Log folder (what ``save(log, path, format="parquet")`` writes) holds
``imu.parquet``, ``pose.parquet``, optionally ``truth.parquet``, and
``meta.json``; Parquet keeps int64 stamps and float64 values bit for bit.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from estwork.errors import DataError
from estwork.io.log import Log, LogMeta
from estwork.io.parquet import read_frame, write_frame
from estwork.io.text import numbers_or_error
from estwork.outputs import scratch_dir

__all__ = [
    "meta_from_dict",
    "meta_to_dict",
    "read_log_dir",
    "read_stream_file",
    "stream_kind",
    "write_log_dir",
]


def stream_kind(columns: list[str]) -> str:
    """Which stream a canonical table holds: ``imu``, ``truth`` or ``pose``."""
    if "ax" in columns:
        return "imu"
    if "vx" in columns:
        return "truth"
    return "pose"


def _to_frame(frame: pd.DataFrame, where: str, first_line: int | None) -> pd.DataFrame:
    if frame.index.name != "t_ns":
        if "t_ns" not in frame.columns:
            msg = f"{where}: no 't_ns' column; canonical tables are indexed by integer t_ns."
            raise DataError(msg)
        frame = frame.set_index("t_ns")
    if frame.index.dtype != np.int64:
        msg = f"{where}: 't_ns' must hold integer nanoseconds, got {frame.index.dtype}."
        raise DataError(msg)
    if type(frame.index) is pd.Index and all(
        d == (np.int64 if c == "t_recv_ns" else np.float64) for c, d in frame.dtypes.items()
    ):
        return frame  # already canonical: kept as read, not copied into one block
    out = {}
    for col in frame.columns:
        if col == "t_recv_ns":
            if not pd.api.types.is_integer_dtype(frame[col]):
                msg = f"{where}: 't_recv_ns' must hold integer nanoseconds, got {frame[col].dtype}."
                raise DataError(msg)
            out[col] = frame[col].to_numpy(dtype=np.int64)
        else:
            try:
                out[col] = frame[col].to_numpy(dtype=np.float64)
            except (TypeError, ValueError):
                out[col] = numbers_or_error(frame[col], where=where, name=str(col), first_line=first_line)
    result = pd.DataFrame(out, index=pd.Index(frame.index.to_numpy(np.int64), name="t_ns"))
    return result


def read_stream_file(path: Path, fmt: str) -> tuple[str, pd.DataFrame]:
    """Read a canonical CSV or Parquet stream file.

    Returns:
        ``(kind, frame)``; IMU and pose frames without ``t_recv_ns`` get it equal to ``t_ns``.
    """
    where = str(path)
    if fmt == "parquet":
        frame = read_frame(path)
    else:
        try:
            frame = pd.read_csv(path, comment=None, dtype={"t_ns": np.int64, "t_recv_ns": np.int64})
        except (ValueError, pd.errors.ParserError) as err:
            msg = f"{where}: cannot read as canonical CSV: {err}"
            raise DataError(msg) from None
        frame.columns = [c.lstrip("#").strip() for c in frame.columns]
    frame = _to_frame(frame, where, None if fmt == "parquet" else 2)
    kind = stream_kind(list(frame.columns))
    if kind != "truth" and "t_recv_ns" not in frame.columns:
        frame.insert(0, "t_recv_ns", frame.index.to_numpy())
    return kind, frame


def meta_to_dict(meta: LogMeta) -> dict[str, Any]:
    """LogMeta as JSON-ready dict."""
    d = dataclasses.asdict(meta)
    for key in ("p_bs", "q_bs"):
        if d[key] is not None:
            d[key] = list(d[key])
    return d


def meta_from_dict(d: dict[str, Any]) -> LogMeta:
    """Inverse of :func:`meta_to_dict`."""
    d = dict(d)
    for key in ("p_bs", "q_bs"):
        if d.get(key) is not None:
            d[key] = tuple(float(v) for v in d[key])
    known = {f.name for f in dataclasses.fields(LogMeta)}
    return LogMeta(**{k: v for k, v in d.items() if k in known})


def write_log_dir(log: Log, path: Path, extra_json: dict[str, Any] | None = None) -> None:
    """Write a Log folder atomically (a temporary sibling renamed into place)."""
    tmp = scratch_dir(path)
    try:
        write_frame(log.imu, tmp / "imu.parquet")  # indexed by t_ns: the index is a column
        write_frame(log.pose, tmp / "pose.parquet")
        if log.truth is not None:
            write_frame(log.truth, tmp / "truth.parquet")
        doc = {"meta": meta_to_dict(log.meta), **(extra_json or {})}
        (tmp / "meta.json").write_text(json.dumps(doc, indent=1, sort_keys=True))
        if path.exists():
            shutil.rmtree(path)
        os.replace(tmp, path)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def read_log_dir(path: Path) -> tuple[Log, dict[str, Any]]:
    """Read a Log folder; returns the Log and the whole ``meta.json`` document."""
    try:
        doc = json.loads((path / "meta.json").read_text())
        imu = read_frame(path / "imu.parquet")
        pose = read_frame(path / "pose.parquet")
        truth = read_frame(path / "truth.parquet") if (path / "truth.parquet").exists() else None
    except (OSError, ValueError) as err:
        msg = f"{str(path)!r}: cannot read the estwork log folder: {err}"
        raise DataError(msg) from None
    imu = _to_frame(imu, f"{path}/imu.parquet", None)
    pose = _to_frame(pose, f"{path}/pose.parquet", None)
    truth = _to_frame(truth, f"{path}/truth.parquet", None) if truth is not None else None
    return Log(imu, pose, truth, meta_from_dict(doc.get("meta", {}))), doc
