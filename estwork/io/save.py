"""``estwork.io.save``: a Log to ROS 1, ROS 2 (sqlite3, mcap), EuRoC or Parquet."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from estwork.errors import DataError
from estwork.io.formats import FORMATS, writable_formats
from estwork.io.log import Log
from estwork.outputs import commit, make_parent, scratch_dir

__all__ = ["LOG_MARKER", "MULTI_POSE_FORMATS", "SAVE_FORMATS", "save"]

LOG_MARKER = ".estwork.json"
"""Marker file of a log folder estwork wrote: the name of ``estwork.outputs.MARKER`` (which
sits above ``io`` in the layers), with ``{"kind": "log", "complete": true}``."""

SAVE_FORMATS: tuple[str, ...] = writable_formats()
"""Formats :func:`save` writes: those of the registry that have a writer."""


MULTI_POSE_FORMATS: tuple[str, ...] = ("ros1", "ros2", "mcap")
"""Formats that write every pose sensor of a log (each on its own topic)."""


def save(
    log: Log,
    path: str | Path,
    *,
    format: str,
    overwrite: bool = False,
    compress: bool = False,
) -> Path:
    """Write a Log; reading the result with :func:`estwork.io.load` gives the same Log.

    Formats: ``ros1`` (a ``.bag`` file), ``ros2`` (a ROS 2 bag folder, sqlite3),
    ``mcap`` (a ROS 2 bag folder with MCAP storage, or a bare MCAP file when
    ``path`` ends in ``.mcap``), ``euroc`` (an ASL folder) and ``parquet`` (a Log
    folder).  Output is written to a temporary sibling and renamed into place,
    so an interrupted write leaves nothing behind; with ``overwrite`` the new output
    replaces the old one in one step (the old one stays if the write fails).  Folders
    get the marker :data:`LOG_MARKER` (kind ``log``), so that ``--force``
    recognises them as estwork's own.

    Args:
        log: The Log.
        path: Output path.
        format: One of :data:`SAVE_FORMATS`.
        overwrite: Replace an existing output instead of refusing.
        compress: Compress bag chunks (ROS 1 bz2, MCAP zstd, ROS 2 sqlite3 zstd file).

    Returns:
        The path written.

    Raises:
        DataError: Unknown format, the output exists and ``overwrite`` is False, or the log
            has several pose sensors and the format keeps one.
    """
    path = Path(path)
    fmt = FORMATS.get(format)
    if fmt is None or fmt.write is None:
        msg = f"Unknown output format {format!r}; choose one of {list(SAVE_FORMATS)}."
        raise DataError(msg)
    if log.extra_poses and format not in MULTI_POSE_FORMATS:
        topics = [s.topic for s in log.pose_streams]
        msg = (
            f"the log has {len(topics)} pose sensors {topics} and {format!r} keeps one; write it as one "
            f"of {list(MULTI_POSE_FORMATS)}"
        )
        raise DataError(msg)
    exists = path.exists() or path.is_symlink()
    if exists and not overwrite:
        msg = f"{str(path)!r} exists already; remove it or choose another output path."
        raise DataError(msg)
    make_parent(path)
    staging = scratch_dir(path)
    try:
        tmp = staging / path.name
        fmt.write(log, tmp, compress)
        if tmp.is_dir():
            marker = {"kind": "log", "complete": True, "format": format}
            text = json.dumps(marker, indent=1, sort_keys=True) + "\n"
            (tmp / LOG_MARKER).write_text(text, encoding="utf-8")
        commit(tmp, path, lambda new, out: _replace(new, out, staging))
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return path


def _replace(tmp: Path, out: Path, staging: Path) -> None:
    """Move the finished ``tmp`` to ``out``; an existing ``out`` is set aside first, removed last.

    A file replaces a file in one ``os.replace``.  Otherwise the old output is renamed into
    ``staging`` (same folder, same file system) and the new one renamed into place right after,
    so ``out`` holds the old output or the new one, never a mix.
    """
    if not (out.exists() or out.is_symlink()):
        os.replace(tmp, out)
        return
    if not tmp.is_dir() and not out.is_dir():
        os.replace(tmp, out)
        return
    os.replace(out, staging / ".old")
    os.replace(tmp, out)
