"""Bags written by rosbags itself, in every storage and compression, decode like ``deserialize``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_typestore

from estwork.io.bag import open_bag, read_topics
from estwork.io.messages import LAYOUTS, SPECS
from estwork.io.rosmsg import floats_from_message
from tests.io.msgbuild import message_from_floats

TYPES = [
    "sensor_msgs/msg/Imu",
    "geometry_msgs/msg/PoseWithCovarianceStamped",
    "geometry_msgs/msg/TransformStamped",
    "nav_msgs/msg/Odometry",
    "geometry_msgs/msg/PointStamped",
]


def _messages(ros1: bool, rng: np.random.Generator) -> list[tuple[str, str, int, object]]:
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    out = []
    for k, msgtype in enumerate(TYPES):
        layout = LAYOUTS[msgtype]
        for i in range(40):
            t_ns = 10**18 + i * 5_000_000 + k
            floats = rng.normal(size=layout.n_floats)
            # frame ids of varying length shift every later field
            msg = message_from_floats(
                ts, layout, t_ns, floats, frame_id="f" * (i % 5), child_frame_id="c" * (i % 3), seq=i
            )
            out.append((f"/t{k}", msgtype, t_ns + 3_000_000 * (i % 4), msg))
    out.sort(key=lambda m: m[2])
    return out


def _write_ros1(path: Path, compression: str | None, rng: np.random.Generator) -> None:
    ts = get_typestore(Stores.ROS1_NOETIC)
    writer = Writer1(path)
    if compression:
        writer.set_compression(getattr(Writer1.CompressionFormat, compression))
    writer.chunk_threshold = 4096  # many chunks, so connection records sit inside chunks
    with writer:
        conns: dict[str, object] = {}
        for topic, msgtype, t_log, msg in _messages(True, rng):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=ts)
            writer.write(conns[topic], t_log, ts.serialize_ros1(msg, msgtype))


def _write_ros2(path: Path, storage: str, mode: str | None, rng: np.random.Generator) -> None:
    ts = get_typestore(Stores.ROS2_HUMBLE)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    writer = Writer2(path, version=9, storage_plugin=plugin)
    if mode:
        writer.set_compression(getattr(CompressionMode, mode), CompressionFormat.ZSTD)
    with writer:
        conns: dict[str, object] = {}
        for topic, msgtype, t_log, msg in _messages(False, rng):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=ts)
            writer.write(conns[topic], t_log, ts.serialize_cdr(msg, msgtype))


CASES = [
    ("ros1", None),
    ("ros1", "BZ2"),
    ("ros1", "LZ4"),
    ("sqlite3", None),
    ("sqlite3", "MESSAGE"),
    ("sqlite3", "FILE"),
    ("mcap", None),
    ("mcap", "MESSAGE"),
    ("mcap", "STORAGE"),
]


@pytest.mark.parametrize(("storage", "compression"), CASES, ids=[f"{s}-{c}" for s, c in CASES])
def test_every_storage_decodes_exactly_like_rosbags(
    tmp_path: Path, storage: str, compression: str | None
) -> None:
    rng = np.random.default_rng(7)
    path = tmp_path / ("b.bag" if storage == "ros1" else "b")
    if storage == "ros1":
        _write_ros1(path, compression, rng)
    else:
        _write_ros2(path, storage, compression, rng)
    with open_bag(path, ros1=storage == "ros1") as src:
        data = read_topics(src, sorted(src.topics))
    with AnyReader([path]) as reader:
        for topic, info in reader.topics.items():
            layout = LAYOUTS[info.msgtype]
            fields = list(SPECS[info.msgtype].fields)
            ref = [
                (log_ns, *floats_from_message(reader.deserialize(raw, c.msgtype), layout))
                for c, log_ns, raw in reader.messages(connections=info.connections)
            ]
            dec = data[topic].decoded
            np.testing.assert_array_equal(dec.t_recv_ns, [r[0] for r in ref])
            np.testing.assert_array_equal(dec.t_ns, [r[1] for r in ref])
            np.testing.assert_array_equal(dec.floats, np.array([r[2][fields] for r in ref]))
            assert set(dec.frame_ids) == {r[3] for r in ref}
            if layout.child_frame:
                assert set(dec.child_frame_ids) == {r[4] for r in ref}
