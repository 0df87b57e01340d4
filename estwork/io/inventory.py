"""What a log holds, stream by stream: the data behind ``estwork info``.

A cached inventory is found without detecting the format, and so without importing
pandas or the decoders (the format registry imports them all).
"""

from __future__ import annotations

import warnings
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING

from estwork.errors import DataError, DataWarning
from estwork.io.cache import cache_get_json, cache_key, cache_put_json
from estwork.io.streaminfo import Inventory, StreamInfo, frame_info

if TYPE_CHECKING:
    from estwork.io.format import Format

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
    key = cache_key(path, {"inventory": INVENTORY_VERSION}) if cache and _keyed_before_detection(path) else ""
    hit = _cached(key) if key else None
    if hit is not None:
        return _reissued(hit, str(path))
    from estwork.io.format import Option
    from estwork.io.formats import detect

    fmt = detect(path)
    if not (cache and fmt.takes(Option.CACHE)):
        key = ""
    elif not key:
        key = cache_key(path, {"inventory": INVENTORY_VERSION})
        hit = _cached(key)
        if hit is not None:
            return _reissued(hit, str(path))
    streams, notes = _read_streams(path, fmt, progress)
    if key:
        doc = {"format": fmt.name, "streams": [asdict(s) for s in streams], "notes": list(notes)}
        cache_put_json(key, doc)
    return Inventory(str(path), fmt.name, streams, notes, cacheable=fmt.takes(Option.CACHE))


INVENTORY_VERSION = 2
"""Part of the cache key of an inventory: bump when :class:`StreamInfo` or the document changes."""


def _keyed_before_detection(path: Path) -> bool:
    """Whether a cache entry of ``path`` is looked for before its format is detected.

    Files and ROS 2 bag folders (``metadata.yaml``, the first format detection tries)
    cost little to key: a file's content fingerprint reads at most about 4 MiB.  Other
    folders (EuRoC, with one file per camera frame) are detected first, and keyed only
    when their format is cached.
    """
    return path.is_file() or (path / "metadata.yaml").is_file()


def _reissued(hit: Inventory, path: str) -> Inventory:
    """A cached inventory under the path as given now, its warnings issued again."""
    for note in hit.notes:
        warnings.warn(note, DataWarning, stacklevel=3)
    return Inventory(path, hit.format, hit.streams, hit.notes, cacheable=True)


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


def _cached(key: str) -> Inventory | None:
    """The cached inventory (path left empty), or None on a miss or an unreadable entry."""
    doc = cache_get_json(key)
    if doc is None:
        return None
    try:
        fmt = doc["format"]
        streams = tuple(StreamInfo(**entry) for entry in doc["streams"])
        notes = tuple(str(n) for n in doc["notes"])
    except (KeyError, TypeError):
        return None
    return Inventory("", fmt, streams, notes, cacheable=True) if streams and isinstance(fmt, str) else None
