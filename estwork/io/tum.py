"""TUM trajectory text: ``t px py pz qx qy qz qw`` (seconds; optional ``vx vy vz``)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from estwork.errors import DataError
from estwork.io.schema import make_frame
from estwork.io.text import read_numeric_table

__all__ = ["format_seconds", "read_tum", "write_tum", "write_tum_columns"]


def read_tum(path: Path, *, where: str) -> pd.DataFrame:
    """Read a TUM trajectory as a truth frame (not yet validated).

    Eight columns give position and orientation, and velocity is then
    differentiated from position; eleven columns (Blackbird style) carry the
    world-frame velocity too.

    Args:
        path: Text file, whitespace separated, ``#`` comments.
        where: Name for messages.

    Returns:
        Truth frame indexed by ``t_ns``.
    """
    table = read_numeric_table(path, sep="whitespace", n_min=8, scale_ns=1_000_000_000, where=where)
    v = table.values
    if v.shape[1] not in (7, 10):
        msg = (
            f"{where}: TUM rows need 8 columns (t px py pz qx qy qz qw) or 11 (with vx vy vz), "
            f"got {v.shape[1] + 1}."
        )
        raise DataError(msg)
    t_ns = table.t_ns
    if v.shape[1] == 10:
        vel = v[:, 7:10]
    else:
        from estwork.io.derive import differentiate

        # a row repeated exactly gets its first's velocity: validation then drops it as a duplicate
        first = np.concatenate([[True], (np.diff(t_ns) != 0) | (np.diff(v, axis=0) != 0).any(axis=1)])
        vel = differentiate(t_ns[first], v[first, 0:3])[np.cumsum(first) - 1]
    cols = {
        "px": v[:, 0],
        "py": v[:, 1],
        "pz": v[:, 2],
        "vx": vel[:, 0],
        "vy": vel[:, 1],
        "vz": vel[:, 2],
        "qx": v[:, 3],
        "qy": v[:, 4],
        "qz": v[:, 5],
        "qw": v[:, 6],
    }
    return make_frame(t_ns, cols)


TUM_BLOCK_ROWS = 20_000
"""Rows :func:`write_tum` formats at a time."""


def format_seconds(t_ns: np.ndarray) -> list[str]:
    """Integer nanoseconds as exact decimal seconds (``1403636580.838560000``)."""
    t = np.asarray(t_ns, dtype=np.int64)
    return [
        f"{s}.{ns:09d}"
        for s, ns in zip((t // 1_000_000_000).tolist(), (t % 1_000_000_000).tolist(), strict=False)
    ]


def write_tum(path: Path, t_ns: np.ndarray, p_w: np.ndarray, q_xyzw: np.ndarray) -> None:
    """Write a TUM trajectory with exact stamps and round-trip float precision.

    Args:
        path: Output file.
        t_ns: Stamps [ns], shape (N,).
        p_w: Positions [m], shape (N, 3).
        q_xyzw: Orientations, shape (N, 4).
    """
    p_w, q_xyzw = np.asarray(p_w), np.asarray(q_xyzw)
    write_tum_columns(path, t_ns, [p_w[:, j] for j in range(3)] + [q_xyzw[:, j] for j in range(4)])


def write_tum_columns(path: Path, t_ns: np.ndarray, columns: Sequence[np.ndarray]) -> None:
    """:func:`write_tum` of the seven columns ``px py pz qx qy qz qw``, each (N,), read in blocks.

    Nothing of the size of the trajectory is allocated: the columns may be a frame's own
    arrays (or broadcast constants), and only :data:`TUM_BLOCK_ROWS` rows are formatted at a time.

    Args:
        path: Output file.
        t_ns: Stamps [ns], shape (N,).
        columns: Positions [m] then the orientation (x, y, z, w), seven arrays of shape (N,).

    Raises:
        ValueError: Not seven columns of N values.
    """
    t_ns = np.asarray(t_ns)
    if len(columns) != 7 or any(np.shape(c) != t_ns.shape for c in columns):
        msg = f"write_tum_columns takes 7 columns of shape {t_ns.shape}, got {[np.shape(c) for c in columns]}"
        raise ValueError(msg)
    with path.open("w") as fh:
        fh.write("# t px py pz qx qy qz qw\n")
        # in blocks of rows: Python floats of a whole hour at 200 Hz would take ~200 MB at once
        for start in range(0, len(t_ns), TUM_BLOCK_ROWS):
            rows = slice(start, start + TUM_BLOCK_ROWS)
            stamps = format_seconds(t_ns[rows])
            body = np.column_stack([c[rows] for c in columns])
            for s, row in zip(stamps, body.tolist(), strict=False):
                fh.write(s + " " + " ".join(repr(float(x)) for x in row) + "\n")
