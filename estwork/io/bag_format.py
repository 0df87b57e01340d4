"""ROS 1 bags, ROS 2 bags (sqlite3, MCAP) and bare ``.mcap``/``.db3`` files as registry formats.

Detection, choosing topics by role, turning decoded topics into a Log's streams,
the per-topic summary of ``estwork info`` and writing.  Decoding is
:mod:`estwork.io.bag`, writing :mod:`estwork.io.bag_write`.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from estwork.conventions import QUAT_COLUMNS
from estwork.errors import DataError
from estwork.io import bag as bagio
from estwork.io.format import Probe, ReadRequest, Streams, pick
from estwork.io.log import Log, LogMeta
from estwork.io.messages import SPECS, MessageRole, TopicRole, spec_for, topic_role
from estwork.io.progress import progress_bar
from estwork.io.schema import empty_imu, empty_pose
from estwork.io.streaminfo import StreamInfo, stream_summary

__all__ = [
    "bag_path",
    "bag_streams",
    "is_db3",
    "is_mcap",
    "is_ros1",
    "is_ros2_folder",
    "read_bag",
    "write_mcap",
    "write_ros1",
    "write_ros2",
]

_ROS1_MAGIC = b"#ROSBAG V"
_MCAP_MAGIC = b"\x89MCAP0\r\n"
_SQLITE_MAGIC = b"SQLite format 3\x00"


def is_ros1(probe: Probe) -> bool:
    """A ROS 1 bag file."""
    return probe.head.startswith(_ROS1_MAGIC)


def is_ros2_folder(probe: Probe) -> bool:
    """A ROS 2 bag folder (``metadata.yaml``)."""
    return probe.is_dir and (probe.path / "metadata.yaml").is_file()


def is_mcap(probe: Probe) -> bool:
    """A bare MCAP file."""
    return probe.head.startswith(_MCAP_MAGIC)


def is_db3(probe: Probe) -> bool:
    """A bare ROS 2 sqlite3 file."""
    return probe.head.startswith(_SQLITE_MAGIC)


@contextmanager
def bag_path(path: Path, ros1: bool, mcap: bool) -> Iterator[Path]:
    """A path AnyReader accepts: it tells ROS 1 from ROS 2 by the ``.bag`` suffix.

    Args:
        path: The bag as given.
        ros1: Whether its content is a ROS 1 bag.
        mcap: Whether its content is MCAP (else sqlite3), for a ROS 2 file named ``.bag``.

    Yields:
        ``path``, or a symlink to it with the suffix of its content.
    """
    wrong = not ros1 and path.suffix == ".bag" and path.is_file()
    if not wrong:
        yield path
        return
    with tempfile.TemporaryDirectory(prefix="estwork-") as tmp:
        link = Path(tmp) / (path.stem + (".mcap" if mcap else ".db3"))
        os.symlink(path.resolve(), link)
        yield link


@contextmanager
def _open(path: Path) -> Iterator[bagio.BagSource]:
    head = b""
    if path.is_file():
        with path.open("rb") as fh:
            head = fh.read(16)
    ros1 = head.startswith(_ROS1_MAGIC)
    with bag_path(path, ros1, head.startswith(_MCAP_MAGIC)) as bp, bagio.open_bag(bp, ros1=ros1) as source:
        yield source


def _format_name(path: Path, source: bagio.BagSource) -> str:
    if not source.cdr:
        return "ros1"
    if path.is_file():
        with path.open("rb") as fh:
            return "ros2-mcap" if fh.read(1) == b"\x89" else "ros2-sqlite3"
    return "ros2-mcap" if any(path.glob("*.mcap")) else "ros2-sqlite3"


def _valid_types(role: str) -> list[str]:
    """Message types that may serve as the ``IMU``, ``pose`` or ``truth`` stream."""
    roles = (MessageRole.IMU,) if role == "IMU" else (MessageRole.POSE, MessageRole.POSITION)
    return [name for name, spec in SPECS.items() if spec.role in roles]


def _check_topic(topics: dict[str, str], topic: str, role: str, where: str) -> None:
    if not topic:
        return
    valid = _valid_types(role)
    if topic not in topics:
        have = sorted(t for t, m in topics.items() if m in valid)
        msg = f"{role} topic {topic!r} not in {where}; topics of a {role} type: {have}."
        raise DataError(msg)
    if topics[topic] not in valid:
        msg = f"{role} topic {topic!r} in {where} is {topics[topic]}; a {role} topic must be one of {valid}."
        raise DataError(msg)


def _is_vector(topics: dict[str, str], topic: str) -> bool:
    spec = spec_for(topics.get(topic, ""))
    return spec is not None and spec.role is MessageRole.VECTOR


def read_bag(path: Path, request: ReadRequest) -> Streams:
    """A bag's IMU, pose and truth topics, chosen by role unless named.

    Raises:
        DataError: A named topic is missing or of the wrong type, the choice is
            ambiguous, or the bag is damaged.
    """
    where = str(path)
    with _open(path) as reader:
        topics = dict(reader.topics)
        roles = {t: topic_role(t, m) for t, m in topics.items()}
        imus = [t for t, r in roles.items() if r is TopicRole.IMU]
        poses = [t for t, r in roles.items() if r in (TopicRole.POSE, TopicRole.POSITION)]
        truths = [t for t, r in roles.items() if r is TopicRole.TRUTH]
        imu_t = pick("IMU topic", request.imu_topic, imus, where, "--imu-topic")
        pose_t = pick("pose topic", request.pose_topic, poses, where, "--pose-topic")
        truth_t = (  # a topic named as the pose is not also taken as the truth
            pick("truth topic", None, [t for t in truths if t != pose_t], where, "--truth")
            if request.truth_topic is None
            else request.truth_topic
        )
        for topic, role in ((imu_t, "IMU"), (pose_t, "pose"), (truth_t, "truth")):
            _check_topic(topics, topic, role, where)
        leaves = {"velocity": "velocity", "accel": "bias_accel", "gyro": "bias_gyro"}
        bias = {
            k: f"{truth_t}/{leaf}"
            for k, leaf in leaves.items()
            if truth_t and _is_vector(topics, f"{truth_t}/{leaf}")
        }
        extrinsic = f"{pose_t}/extrinsic" if pose_t else ""
        if roles.get(extrinsic) is not TopicRole.EXTRINSIC:
            extrinsic = ""
        wanted = list(dict.fromkeys(t for t in (imu_t, pose_t, truth_t, *bias.values(), extrinsic) if t))
        tick, close = progress_bar(
            sum(reader.counts[t] for t in wanted), request.progress, f"loading {path.name}"
        )
        try:
            data = bagio.read_topics(reader, wanted, tick=tick)
        finally:
            close()
        imu = bagio.to_imu_frame(data[imu_t], where) if imu_t else empty_imu()
        pose = bagio.to_pose_frame(data[pose_t], where) if pose_t else empty_pose()
        truth = (
            bagio.to_truth_frame(data[truth_t], where, {k: data[t] for k, t in bias.items()})
            if truth_t
            else None
        )
        frame_ids: dict[str, str] = {}
        for key, topic in (("imu", imu_t), ("pose", pose_t), ("truth", truth_t)):
            if topic:
                dec = data[topic].decoded
                if dec.frame_ids:
                    frame_ids[key] = dec.frame_ids[0]
                if dec.child_frame_ids:
                    frame_ids[f"{key}_child"] = dec.child_frame_ids[0]
        if "pose" in frame_ids:
            frame_ids.setdefault("world", frame_ids["pose"])
        p_bs: tuple[float, float, float] | None = None
        q_bs: tuple[float, float, float, float] | None = None
        if extrinsic and len(data[extrinsic].decoded.t_ns):
            ext = data[extrinsic].decoded
            t_bs = SPECS[topics[extrinsic]].values(ext, ("px", "py", "pz", *QUAT_COLUMNS))[0]
            p_bs = (float(t_bs[0]), float(t_bs[1]), float(t_bs[2]))
            q_bs = (float(t_bs[3]), float(t_bs[4]), float(t_bs[5]), float(t_bs[6]))
            if ext.child_frame_ids:
                frame_ids.setdefault("pose_child", ext.child_frame_ids[0])
        meta = LogMeta(
            source=where,
            format=_format_name(path, reader),
            imu_topic=imu_t,
            pose_topic=pose_t,
            truth_topic=truth_t,
            msgtypes={t: topics[t] for t in wanted},
            frame_ids=frame_ids,
            p_bs=p_bs,
            q_bs=q_bs,
        )
    return Streams(imu, pose, truth, meta)


def bag_streams(path: Path, progress: bool) -> list[StreamInfo]:
    """Every topic of a bag; those of a supported type decoded and summarised."""
    streams: list[StreamInfo] = []
    with _open(path) as reader:
        decodable = [t for t, m in reader.topics.items() if m in SPECS]
        tick, close = progress_bar(sum(reader.counts[t] for t in decodable), progress, f"reading {path.name}")
        try:
            data = bagio.read_topics(reader, decodable, tick=tick)
        finally:
            close()
        for topic, msgtype in sorted(reader.topics.items()):
            role = topic_role(topic, msgtype)
            if topic not in data:
                streams.append(StreamInfo(topic, msgtype, role.value, reader.counts[topic]))
                continue
            dec = data[topic].decoded
            spec = spec_for(msgtype)
            has_q = False
            if spec is not None and role is TopicRole.IMU:
                q = spec.values(dec, QUAT_COLUMNS)
                valid = spec.values(dec, ("orientation_cov0",))[:, 0] != -1
                has_q = bool(len(q)) and bool((valid & np.any(q, axis=1)).all())
            elif spec is not None and role in (TopicRole.POSE, TopicRole.TRUTH) and spec.has(*QUAT_COLUMNS):
                has_q = bool(np.any(spec.values(dec, QUAT_COLUMNS)))
                if not has_q and role is TopicRole.POSE:
                    role = TopicRole.POSITION
            streams.append(
                StreamInfo(
                    topic,
                    msgtype,
                    role.value,
                    len(dec.t_ns),
                    frame_id=dec.frame_ids[0] if dec.frame_ids else "",
                    child_frame_id=dec.child_frame_ids[0] if dec.child_frame_ids else "",
                    has_orientation=has_q,
                    **stream_summary(dec.t_ns, dec.t_recv_ns),
                )
            )
    return streams


def write_ros1(log: Log, path: Path, compress: bool) -> None:
    """A ROS 1 ``.bag`` file (bz2 chunks when ``compress``)."""
    from estwork.io.bag_write import write_bag

    write_bag(log, path, storage="ros1", compress=compress)


def write_ros2(log: Log, path: Path, compress: bool) -> None:
    """A ROS 2 bag folder with sqlite3 storage."""
    from estwork.io.bag_write import write_bag

    write_bag(log, path, storage="sqlite3", compress=compress)


def write_mcap(log: Log, path: Path, compress: bool) -> None:
    """A ROS 2 bag folder with MCAP storage, or a bare MCAP file when ``path`` ends in ``.mcap``."""
    from estwork.io.bag_write import write_bag

    write_bag(log, path, storage="mcap", compress=compress)
