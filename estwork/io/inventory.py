"""What a log holds, stream by stream: the data behind ``estwork info``."""

from __future__ import annotations

import warnings
from dataclasses import asdict
from pathlib import Path

from estwork.errors import DataError, DataWarning
from estwork.io.cache import cache_get_json, cache_key, cache_put_json
from estwork.io.format import Format, Option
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


def inventory(path: str | Path, *, progress: bool = False, cache: bool = True) -> Inventory:
    """Describe every stream of a log without choosing topics.

    Args:
        path: Any log :func:`estwork.io.load` reads.
        progress: Show a progress bar while decoding a bag.
        cache: Keep the stream list of a bag in the cache of :mod:`estwork.io.cache` (keyed
            like a load), so that a second ``estwork info`` decodes nothing.

    Returns:
        The inventory; warnings met on the way are in ``notes`` (and issued).

    Raises:
        DataError: The input is missing, damaged or no log.
    """
    path = Path(path)
    fmt = detect(path)
    key = cache_key(path, {"inventory": INVENTORY_VERSION}) if cache and fmt.takes(Option.CACHE) else ""
    hit = _cached(key) if key else None
    if hit is not None:
        streams, notes = hit
        for note in notes:
            warnings.warn(note, DataWarning, stacklevel=2)
        return Inventory(str(path), fmt.name, streams, notes)
    streams, notes = _read_streams(path, fmt, progress)
    if key:
        cache_put_json(key, {"streams": [asdict(s) for s in streams], "notes": list(notes)})
    return Inventory(str(path), fmt.name, streams, notes)


INVENTORY_VERSION = 1
"""Part of the cache key of an inventory: bump when :class:`StreamInfo` changes."""


def _read_streams(path: Path, fmt: Format, progress: bool) -> tuple[tuple[StreamInfo, ...], tuple[str, ...]]:
    """The streams of ``path`` and the warnings met reading them (issued too).

    Raises:
        DataError: The input is damaged or holds no stream.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", DataWarning)
        streams = fmt.streams(path, progress) if fmt.streams is not None else _loaded_streams(path, fmt.name)
    notes = tuple(str(w.message) for w in caught if issubclass(w.category, DataWarning))
    for w in caught:
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    if not streams:
        msg = f"{str(path)!r} holds no stream estwork can read."
        raise DataError(msg)
    return tuple(streams), notes


def _cached(key: str) -> tuple[tuple[StreamInfo, ...], tuple[str, ...]] | None:
    """The cached streams and notes of an inventory, or None on a miss or an unreadable entry."""
    doc = cache_get_json(key)
    if doc is None:
        return None
    try:
        streams = tuple(StreamInfo(**entry) for entry in doc["streams"])
        notes = tuple(str(n) for n in doc["notes"])
    except (KeyError, TypeError):
        return None
    return (streams, notes) if streams else None
