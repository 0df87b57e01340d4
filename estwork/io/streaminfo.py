"""What one stream of a log holds (:class:`StreamInfo`) and all of them (:class:`Inventory`).

numpy is imported by the functions that compute summaries, so that a cached inventory
is read back without it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np
    import pandas as pd

__all__ = ["Inventory", "StreamInfo", "frame_info", "stream_summary"]


@dataclass(frozen=True, slots=True)
class StreamInfo:
    """Summary of one stream.

    Attributes:
        name: Topic or EuRoC stream.
        msgtype: Message type or stream kind.
        role: ``imu``, ``pose``, ``position``, ``truth`` or ``other``.
        count: Messages or rows.
        rate_hz: Median rate from the stamps [Hz] (NaN when not decoded or < 2 rows).
        first_t_ns: First stamp [ns] (-1 when not decoded).
        last_t_ns: Last stamp [ns] (-1 when not decoded).
        delay_median_s: Median of ``t_recv − t_ns`` [s] (NaN when unknown).
        delay_max_s: Maximum of ``t_recv − t_ns`` [s] (NaN when unknown).
        frame_id: ``header.frame_id`` ("" when the format has none).
        child_frame_id: ``child_frame_id`` ("" when none).
        has_orientation: Whether the stream carries a quaternion.
    """

    name: str
    msgtype: str
    role: str
    count: int
    rate_hz: float = float("nan")
    first_t_ns: int = -1
    last_t_ns: int = -1
    delay_median_s: float = float("nan")
    delay_max_s: float = float("nan")
    frame_id: str = ""
    child_frame_id: str = ""
    has_orientation: bool = False

    @property
    def span_s(self) -> float:
        """Time from first to last stamp [s]."""
        return (self.last_t_ns - self.first_t_ns) * 1e-9 if self.first_t_ns >= 0 else float("nan")


@dataclass(frozen=True, slots=True)
class Inventory:
    """All streams of a log.

    Attributes:
        path: The log.
        format: Detected format.
        streams: One entry per stream (topic, EuRoC stream or file).
        notes: Warnings met while reading, one line each.
        cacheable: Whether the format keeps what is read from it in the cache of
            :mod:`estwork.io.cache` (bags), so that more about it may be cached too.
    """

    path: str
    format: str
    streams: tuple[StreamInfo, ...]
    notes: tuple[str, ...] = field(default_factory=tuple)
    cacheable: bool = False

    @property
    def has_truth(self) -> bool:
        """Whether some stream is ground truth."""
        return any(s.role == "truth" for s in self.streams)


def stream_summary(t_ns: np.ndarray[Any, Any], t_recv_ns: np.ndarray[Any, Any] | None) -> dict[str, Any]:
    """First and last stamp, median rate and delays of a stream, as :class:`StreamInfo` fields.

    Args:
        t_ns: Stamps [ns], shape (N,), any order.
        t_recv_ns: Arrival times [ns], shape (N,), or None when unknown.

    Returns:
        Keyword arguments for :class:`StreamInfo` (only those that could be computed).
    """
    import numpy as np

    t = np.sort(np.asarray(t_ns, dtype=np.int64))
    out: dict[str, Any] = {}
    if len(t):
        out["first_t_ns"], out["last_t_ns"] = int(t[0]), int(t[-1])
    dt = np.diff(t)
    dt = dt[dt > 0]
    if len(dt):
        out["rate_hz"] = 1e9 / float(np.median(dt))
    if t_recv_ns is not None and len(t_recv_ns):
        delay = (np.asarray(t_recv_ns, dtype=np.int64) - np.asarray(t_ns, dtype=np.int64)) * 1e-9
        out["delay_median_s"], out["delay_max_s"] = float(np.median(delay)), float(delay.max())
    return out


def frame_info(name: str, msgtype: str, role: str, frame: pd.DataFrame) -> StreamInfo:
    """The summary of a stream already read into a canonical frame."""
    import numpy as np

    t_recv = frame["t_recv_ns"].to_numpy() if "t_recv_ns" in frame.columns else None
    if t_recv is not None and np.array_equal(t_recv, frame.index.to_numpy()):
        t_recv = None  # the format carries no arrival times: say unknown, not zero delay
    return StreamInfo(
        name,
        msgtype,
        role,
        len(frame),
        has_orientation="qw" in frame.columns,
        **stream_summary(frame.index.to_numpy(), t_recv),
    )
