"""What a log holds, stream by stream: the data behind ``estwork info``."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from estwork.errors import DataError, DataWarning
from estwork.io import bag as bagio
from estwork.io import euroc
from estwork.io.detect import BAG_FORMATS, detect_format

__all__ = ["Inventory", "StreamInfo", "inventory"]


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
    """

    path: str
    format: str
    streams: tuple[StreamInfo, ...]
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def has_truth(self) -> bool:
        """Whether some stream is ground truth."""
        return any(s.role == "truth" for s in self.streams)


def _summary(t_ns: np.ndarray, t_recv_ns: np.ndarray | None) -> dict[str, float | int]:
    t = np.sort(np.asarray(t_ns, dtype=np.int64))
    out: dict[str, float | int] = {}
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


def _bag_role(topic: str, msgtype: str) -> str:
    parent, _, leaf = topic.rpartition("/")
    if (
        msgtype == bagio.BIAS_TYPE
        and bagio.is_truth_topic(parent)
        and leaf in ("velocity", "bias_accel", "bias_gyro")
    ):
        return f"truth.{leaf}"
    if msgtype == bagio.EXTRINSIC_TYPE and bagio.is_extrinsic_topic(topic):
        return "extrinsic"
    if msgtype == bagio.IMU_TYPE:
        return "imu"
    if msgtype in bagio.POSE_TYPES:
        if bagio.is_truth_topic(topic):
            return "truth"
        return "position" if msgtype == "geometry_msgs/msg/PointStamped" else "pose"
    return "other"


def _bag_inventory(path: Path, fmt: str, progress: bool) -> list[StreamInfo]:
    from estwork.io.load import bag_path, progress_bar
    from estwork.io.rosmsg import LAYOUTS

    streams: list[StreamInfo] = []
    with bag_path(path, fmt) as bp, bagio.open_bag(bp, ros1=fmt == "ros1") as reader:
        decodable = [t for t, m in reader.topics.items() if m in LAYOUTS]
        total = sum(reader.counts[t] for t in decodable)
        tick, close = progress_bar(total, progress, f"reading {path.name}")
        try:
            data = bagio.read_topics(reader, decodable, tick=tick)
        finally:
            close()
        for topic, msgtype in sorted(reader.topics.items()):
            role = _bag_role(topic, msgtype)
            if topic not in data:
                streams.append(StreamInfo(topic, msgtype, role, reader.counts[topic]))
                continue
            dec = data[topic].decoded
            has_q = False
            if role == "imu":
                q = dec.cols("orientation.", "xyzw")
                has_q = bool(len(q)) and bool(
                    ((dec.col("orientation_covariance[0]") != -1) & np.any(q, axis=1)).all()
                )
            elif role in ("pose", "truth") and msgtype != "geometry_msgs/msg/PointStamped":
                has_q = bool(np.any(dec.cols(bagio._prefix(msgtype)[1], "xyzw")))
                if not has_q and role == "pose":
                    role = "position"
            streams.append(
                StreamInfo(
                    topic,
                    msgtype,
                    role,
                    len(dec.t_ns),
                    frame_id=dec.frame_ids[0] if dec.frame_ids else "",
                    child_frame_id=dec.child_frame_ids[0] if dec.child_frame_ids else "",
                    has_orientation=has_q,
                    **_summary(dec.t_ns, dec.t_recv_ns),  # type: ignore[arg-type]
                )
            )
    return streams


def _frame_info(name: str, msgtype: str, role: str, frame: pd.DataFrame) -> StreamInfo:
    t_recv = frame["t_recv_ns"].to_numpy() if "t_recv_ns" in frame.columns else None
    if t_recv is not None and np.array_equal(t_recv, frame.index.to_numpy()):
        t_recv = None  # the format carries no arrival times: say unknown, not zero delay
    return StreamInfo(
        name,
        msgtype,
        role,
        len(frame),
        has_orientation="qw" in frame.columns,
        **_summary(frame.index.to_numpy(), t_recv),
    )  # type: ignore[arg-type]


def _euroc_inventory(path: Path) -> list[StreamInfo]:
    root = euroc.euroc_root(path)
    assert root is not None
    kinds = {
        "imu0": ("imu", "imu"),
        "leica0": ("position", "position"),
        "vicon0": ("pose", "pose"),
        "state_groundtruth_estimate0": ("truth", "truth"),
        "gt0": ("truth", "truth"),
    }
    streams = []
    for stream, (kind, role) in kinds.items():
        csv = root / stream / "data.csv"
        if not csv.is_file():
            continue
        frame = (
            euroc.read_gt_csv(csv, where=str(csv))
            if kind == "truth"
            else euroc.read_stream(csv, kind, where=str(csv))
        )
        streams.append(_frame_info(stream, f"euroc/{stream}", role, frame))
    return streams


def _ulog_inventory(path: Path) -> list[StreamInfo]:
    from estwork.io.ulog import POSE_TOPICS, ulog_topics

    streams = []
    for topic in sorted(ulog_topics(path), key=lambda t: t.name):
        role = "imu" if topic.name == "sensor_combined" else "pose" if topic.name in POSE_TOPICS else "other"
        streams.append(
            StreamInfo(topic.name, "px4/ulog", role, len(topic.t_ns), **_summary(topic.t_ns, None))
        )  # type: ignore[arg-type]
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
    fmt = detect_format(path)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", DataWarning)
        if fmt in BAG_FORMATS:
            streams = _bag_inventory(path, fmt, progress)
        elif fmt == "euroc":
            streams = _euroc_inventory(path)
        elif fmt == "ulog":
            streams = _ulog_inventory(path)
        else:
            from estwork.io.load import load

            log = load(path, cache=False)
            streams = []
            if len(log.imu):
                streams.append(_frame_info(log.meta.imu_topic or "imu", fmt, "imu", log.imu))
            if len(log.pose):
                role = "pose" if "qw" in log.pose.columns else "position"
                streams.append(_frame_info(log.meta.pose_topic or "pose", fmt, role, log.pose))
            if log.truth is not None:
                streams.append(_frame_info(log.meta.truth_topic or "truth", fmt, "truth", log.truth))
    notes = tuple(str(w.message) for w in caught if issubclass(w.category, DataWarning))
    for w in caught:
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    if not streams:
        msg = f"{str(path)!r} holds no stream estwork can read."
        raise DataError(msg)
    return Inventory(str(path), fmt, tuple(streams), notes)
