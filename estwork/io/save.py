"""``estwork.io.save``: a Log to ROS 1, ROS 2 (sqlite3, mcap), EuRoC or Parquet."""

from __future__ import annotations

from pathlib import Path

from estwork.errors import DataError
from estwork.io.formats import FORMATS, writable_formats
from estwork.io.log import Log

__all__ = ["SAVE_FORMATS", "save"]

SAVE_FORMATS: tuple[str, ...] = writable_formats()
"""Formats :func:`save` writes: those of the registry that have a writer."""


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
    so an interrupted write leaves nothing behind.

    Args:
        log: The Log.
        path: Output path.
        format: One of :data:`SAVE_FORMATS`.
        overwrite: Replace an existing output instead of refusing.
        compress: Compress bag chunks (ROS 1 bz2, MCAP zstd, ROS 2 sqlite3 zstd file).

    Returns:
        The path written.

    Raises:
        DataError: Unknown format, or the output exists and ``overwrite`` is False.
    """
    path = Path(path)
    fmt = FORMATS.get(format)
    if fmt is None or fmt.write is None:
        msg = f"Unknown output format {format!r}; choose one of {list(SAVE_FORMATS)}."
        raise DataError(msg)
    if path.exists() or path.is_symlink():
        if not overwrite:
            msg = f"{str(path)!r} exists already; remove it or choose another output path."
            raise DataError(msg)
        import shutil

        if path.is_dir():
            shutil.rmtree(path)
        else:
            path.unlink()
    path.parent.mkdir(parents=True, exist_ok=True)
    fmt.write(log, path, compress)
    return path
