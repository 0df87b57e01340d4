"""What a log holds, stream by stream: the data behind ``estwork info``."""

from __future__ import annotations

import warnings
from pathlib import Path

from estwork.errors import DataError, DataWarning
from estwork.io.formats import detect
from estwork.io.streaminfo import Inventory, StreamInfo, frame_info

__all__ = ["Inventory", "StreamInfo", "inventory"]


def _loaded_streams(path: Path, fmt: str) -> list[StreamInfo]:
    """The streams :func:`~estwork.io.load` finds, for formats without a stream listing."""
    from estwork.io.load import load

    log = load(path, cache=False)
    streams = []
    if len(log.imu):
        streams.append(frame_info(log.meta.imu_topic or "imu", fmt, "imu", log.imu))
    if len(log.pose):
        role = "pose" if "qw" in log.pose.columns else "position"
        streams.append(frame_info(log.meta.pose_topic or "pose", fmt, role, log.pose))
    if log.truth is not None:
        streams.append(frame_info(log.meta.truth_topic or "truth", fmt, "truth", log.truth))
    return streams


def inventory(path: str | Path, *, progress: bool = False) -> Inventory:
    """Describe every stream of a log without choosing topics.

    Args:
        path: Any log :func:`estwork.io.load` reads.
        progress: Show a progress bar while decoding a bag.

    Returns:
        The inventory; warnings met on the way are in ``notes`` (and issued).

    Raises:
        DataError: The input is missing, damaged or no log.
    """
    path = Path(path)
    fmt = detect(path)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", DataWarning)
        streams = fmt.streams(path, progress) if fmt.streams is not None else _loaded_streams(path, fmt.name)
    notes = tuple(str(w.message) for w in caught if issubclass(w.category, DataWarning))
    for w in caught:
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    if not streams:
        msg = f"{str(path)!r} holds no stream estwork can read."
        raise DataError(msg)
    return Inventory(str(path), fmt.name, tuple(streams), notes)
