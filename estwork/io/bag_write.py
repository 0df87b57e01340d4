"""Writing a Log as a ROS 1 bag, a ROS 2 bag (sqlite3 or MCAP) or a bare MCAP file."""

from __future__ import annotations

import functools
import os
import shutil
import struct
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from estwork.conventions import QUAT_COLUMNS, rotate_batch
from estwork.io.bag_owner import CALLERID, CUSTOM_KEY, CUSTOM_VALUE
from estwork.io.log import PoseStream
from estwork.io.messages import SPECS
from estwork.io.ros1_defs import ros1_definition
from estwork.io.rosmsg import encode_bulk
from estwork.io.schema import POSE_VAR_COLUMNS
from estwork.outputs import commit, replace_dir
from estwork.typing import FloatArray

__all__ = ["write_bag", "write_odometry"]

IMU_TYPE = "sensor_msgs/msg/Imu"
TRUTH_TYPE = "nav_msgs/msg/Odometry"
VECTOR_TYPE = "geometry_msgs/msg/Vector3Stamped"
EXTRINSIC_TYPE = "geometry_msgs/msg/TransformStamped"


def _topic_name(name: str, default: str) -> str:
    name = name or default
    return name if name.startswith("/") else f"/{name}"


def _ros_pose_type(pose: pd.DataFrame, original: str) -> str:
    if "qw" not in pose.columns:
        return "geometry_msgs/msg/PointStamped"
    if any(c in pose.columns for c in POSE_VAR_COLUMNS):
        return "geometry_msgs/msg/PoseWithCovarianceStamped"
    if original in ("geometry_msgs/msg/TransformStamped",):
        return original
    return "geometry_msgs/msg/PoseStamped"


def _floats(frame: pd.DataFrame, msgtype: str, extra: dict[str, FloatArray] | None = None) -> FloatArray:
    """The frame's columns that the message type carries, in its layout (zeros elsewhere)."""
    spec = SPECS[msgtype]
    values = {c: frame[c].to_numpy(dtype=np.float64) for c in spec.column_names if c in frame.columns}
    return spec.layout_floats(values | (extra or {}), len(frame))


def _truth_floats(truth: pd.DataFrame) -> FloatArray:
    extra: dict[str, FloatArray] = {}
    if len(truth):  # REP 105: the twist is in the child (body) frame
        v_b = rotate_batch(
            truth[list(QUAT_COLUMNS)].to_numpy(), truth[["vx", "vy", "vz"]].to_numpy(), inverse=True
        )
        extra = {f"v{a}_b": v_b[:, i] for i, a in enumerate("xyz")}
    return _floats(truth, TRUTH_TYPE, extra)


def _vector_floats(frame: pd.DataFrame, names: list[str]) -> FloatArray:
    values = {a: frame[n].to_numpy(dtype=np.float64) for a, n in zip("xyz", names, strict=True)}
    return SPECS[VECTOR_TYPE].layout_floats(values, len(frame))


@dataclass(frozen=True, slots=True)
class _Stream:
    topic: str
    msgtype: str
    rows: np.ndarray  # (N, size) uint8
    t_log_ns: np.ndarray


def write_bag(
    log: Any,
    path: Path,
    *,
    storage: str,
    compress: bool = False,
    tick: Callable[[int], None] | None = None,
) -> None:
    """Write a Log as a ROS bag, messages in arrival order.

    Topics: the IMU as ``sensor_msgs/Imu``; the pose as ``PoseStamped``
    (``PoseWithCovarianceStamped`` when it has variances, ``PointStamped`` when
    position-only); truth as ``nav_msgs/Odometry`` (twist in the body frame,
    REP 105) plus ``Vector3Stamped`` topics ``<truth>/velocity`` (world frame,
    so that velocities read back bit for bit) and, when the truth has biases,
    ``<truth>/bias_accel`` and ``<truth>/bias_gyro``; the sensor extrinsic ``T_bs``,
    when known, as one ``TransformStamped`` on ``<pose>/extrinsic``; further pose sensors
    (``log.extra_poses``) likewise on their own topics.  Log time is
    ``t_recv_ns`` (truth: ``t_ns``).

    Args:
        log: The :class:`~estwork.io.log.Log`.
        path: Output ``.bag`` file (``ros1``), bag folder (``sqlite3``, ``mcap``) or a
            ``.mcap`` file (``mcap``: a bare MCAP file).
        storage: ``ros1``, ``sqlite3`` or ``mcap``.
        compress: Compress chunks (ROS 1: bz2; MCAP: zstd; sqlite3: not supported).
        tick: Progress callback, called with message counts.
    """
    cdr = storage != "ros1"
    meta = log.meta
    frames = meta.frame_ids
    world = frames.get("world", "world")
    streams: list[_Stream] = []
    if len(log.imu):
        rows = encode_bulk(
            SPECS[IMU_TYPE].layout,
            log.imu.index.to_numpy(),
            _floats(
                log.imu, IMU_TYPE, {"orientation_cov0": np.zeros(len(log.imu))} if "qw" in log.imu else None
            ),
            frame_id=frames.get("imu", "imu"),
            cdr=cdr,
        )
        streams.append(
            _Stream(_topic_name(meta.imu_topic, "/imu"), IMU_TYPE, rows, log.imu["t_recv_ns"].to_numpy())
        )
    extrinsics: list[_Stream] = []
    for sensor in log.pose_streams:  # the first (log.pose), then any further pose sensors
        messages, extrinsic = _pose_streams(sensor, frames, world, cdr=cdr)
        streams.extend(messages)
        extrinsics.extend(extrinsic)
    if log.truth is not None and len(log.truth):
        topic = meta.truth_topic if meta.truth_topic.startswith("/") else "/ground_truth/odometry"
        t_ns = log.truth.index.to_numpy()
        rows = encode_bulk(
            SPECS[TRUTH_TYPE].layout,
            t_ns,
            _truth_floats(log.truth),
            frame_id=frames.get("truth", world),
            child_frame_id=frames.get("truth_child", "body"),
            cdr=cdr,
        )
        streams.append(_Stream(topic, TRUTH_TYPE, rows, t_ns))
        rows = encode_bulk(
            SPECS[VECTOR_TYPE].layout,
            t_ns,
            _vector_floats(log.truth, ["vx", "vy", "vz"]),
            frame_id=frames.get("truth", world),
            cdr=cdr,
        )
        streams.append(_Stream(f"{topic}/velocity", VECTOR_TYPE, rows, t_ns))
        for key, prefix in (("accel", "ba"), ("gyro", "bg")):
            names = [f"{prefix}{a}" for a in "xyz"]
            if all(n in log.truth.columns for n in names):
                rows = encode_bulk(
                    SPECS[VECTOR_TYPE].layout,
                    t_ns,
                    _vector_floats(log.truth, names),
                    frame_id=frames.get("truth_child", "body"),
                    cdr=cdr,
                )
                streams.append(_Stream(f"{topic}/bias_{key}", VECTOR_TYPE, rows, t_ns))
    streams.extend(extrinsics)
    _write_streams(streams, path, storage=storage, compress=compress, tick=tick)


def _pose_streams(
    sensor: PoseStream, frames: dict[str, str], world: str, *, cdr: bool
) -> tuple[list[_Stream], list[_Stream]]:
    """One pose sensor's messages and, when its extrinsic is known, its ``<topic>/extrinsic``."""
    pose = sensor.frame
    if not len(pose):
        return [], []
    msgtype = _ros_pose_type(pose, sensor.msgtype)
    rows = encode_bulk(
        SPECS[msgtype].layout,
        pose.index.to_numpy(),
        _floats(pose, msgtype),
        frame_id=frames.get("pose", world),
        child_frame_id=frames.get("pose_child", "sensor"),
        cdr=cdr,
    )
    topic = _topic_name(sensor.topic, "/pose")
    out = [_Stream(topic, msgtype, rows, pose["t_recv_ns"].to_numpy())]
    if sensor.p_bs is None:
        return out, []
    q_bs = sensor.q_bs if sensor.q_bs is not None else (0.0, 0.0, 0.0, 1.0)
    rows = encode_bulk(
        SPECS[EXTRINSIC_TYPE].layout,
        pose.index.to_numpy()[:1],
        SPECS[EXTRINSIC_TYPE].layout_floats(
            dict(
                zip(
                    ("px", "py", "pz", *QUAT_COLUMNS),
                    np.array([[v] for v in (*sensor.p_bs, *q_bs)]),
                    strict=True,
                )
            ),
            1,
        ),
        frame_id=frames.get("imu", "imu"),
        child_frame_id=frames.get("pose_child", "sensor"),
        cdr=cdr,
    )
    return out, [_Stream(f"{topic}/extrinsic", EXTRINSIC_TYPE, rows, pose["t_recv_ns"].to_numpy()[:1])]


def _write_streams(
    streams: list[_Stream],
    path: Path,
    *,
    storage: str,
    compress: bool,
    tick: Callable[[int], None] | None,
    bulk: bool = True,
) -> None:
    """Write the streams' messages in arrival order (``bulk``: ROS 1 records made in bulk)."""
    from rosbags.rosbag1 import Writer as Writer1

    bare_mcap = storage == "mcap" and path.suffix.lower() == ".mcap"
    tmpdir = Path(tempfile.mkdtemp(prefix=".estwork-", dir=path.parent))
    try:
        target = tmpdir / (path.name if not bare_mcap else path.stem)
        if storage == "ros1":
            writer: Any = Writer1(target)
            if compress:
                writer.set_compression(Writer1.CompressionFormat.BZ2)
        else:
            from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin
            from rosbags.rosbag2 import Writer as Writer2

            plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
            writer = Writer2(target, version=9, storage_plugin=plugin)
            writer.set_custom_data(CUSTOM_KEY, CUSTOM_VALUE)  # estwork's mark (bag_owner)
            if compress:
                mode = CompressionMode.STORAGE if storage == "mcap" else CompressionMode.FILE
                writer.set_compression(mode, CompressionFormat.ZSTD)
        times = np.concatenate([s.t_log_ns for s in streams]) if streams else np.empty(0, np.int64)
        which = (
            np.concatenate([np.full(len(s.t_log_ns), i) for i, s in enumerate(streams)])
            if streams
            else np.empty(0, np.int64)
        )
        row = np.concatenate([np.arange(len(s.t_log_ns)) for s in streams]) if streams else which
        order = np.lexsort((which, times))  # arrival order, IMU before pose on ties
        with writer:
            conns = [_add_connection(writer, s, storage) for s in streams]
            if storage == "ros1" and bulk:
                _write_ros1_messages(writer, [c.id for c in conns], streams, order, which, row, tick)
            else:
                write = writer.write
                done = 0
                for k in order:
                    i = int(which[k])
                    write(conns[i], int(times[k]), streams[i].rows[row[k]].tobytes())
                    done += 1
                    if tick is not None and done % 10_000 == 0:
                        tick(10_000)
                if tick is not None:
                    tick(done % 10_000)
        # through commit: an output checked at the start that something else took meanwhile is kept
        if bare_mcap:
            produced = target / f"{target.name}.mcap"
            commit(produced, path, os.replace)
        elif target.is_dir():
            commit(target, path, replace_dir)  # a ROS 2 bag folder over an existing one, in one step
        else:
            commit(target, path, os.replace)
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)


def _add_connection(writer: Any, stream: _Stream, storage: str) -> Any:
    """The stream's connection; ROS 1 types that estwork writes need no type store."""
    known = ros1_definition(stream.msgtype) if storage == "ros1" else None
    if known is not None:
        return writer.add_connection(
            stream.topic, stream.msgtype, msgdef=known[0], md5sum=known[1], callerid=CALLERID
        )
    if storage == "ros1":
        return writer.add_connection(
            stream.topic, stream.msgtype, typestore=_typestore(False), callerid=CALLERID
        )
    return writer.add_connection(stream.topic, stream.msgtype, typestore=_typestore(True))


@functools.cache
def _typestore(cdr: bool) -> Any:
    """rosbags' Humble (CDR) or Noetic type store."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE if cdr else Stores.ROS1_NOETIC)


_MSGDATA_OP = 2
"""The ROS 1 bag record type of a message (``op=0x02``)."""


def _ros1_records(stream: _Stream, conn_id: int) -> list[bytes]:
    """Each message of ``stream`` as a ROS 1 message data record (header, length, data).

    The bytes of rosbags' ``Writer.write``: a header of the fields ``op``, ``conn`` and
    ``time`` (sec, nsec), each ``uint32 len`` + ``name=value``, then ``uint32 len`` + data.
    """
    n, size = stream.rows.shape
    head = np.frombuffer(
        struct.pack("<L", 38)
        + struct.pack("<L", 4) + b"op=" + bytes([_MSGDATA_OP])
        + struct.pack("<L", 9) + b"conn=" + struct.pack("<L", conn_id)
        + struct.pack("<L", 13) + b"time=" + bytes(8)
        + struct.pack("<L", size),
        dtype=np.uint8,
    )  # fmt: skip
    rec = np.empty((n, len(head) + size), dtype=np.uint8)
    rec[:, : len(head)] = head
    t_ns = stream.t_log_ns.astype(np.int64)
    stamp = np.stack([t_ns // 1_000_000_000, t_ns % 1_000_000_000], axis=1).astype("<u4")
    rec[:, 34:42] = stamp.view(np.uint8).reshape(n, 8)
    rec[:, len(head) :] = stream.rows
    width = rec.shape[1]
    flat = rec.tobytes()
    return [flat[j * width : (j + 1) * width] for j in range(n)]


def _write_ros1_messages(
    writer: Any,
    conn_ids: list[int],
    streams: list[_Stream],
    order: np.ndarray,
    which: np.ndarray,
    row: np.ndarray,
    tick: Callable[[int], None] | None,
) -> None:
    """The messages in ``order`` into an open rosbags ROS 1 ``Writer``, as its ``write`` would.

    Chunks fill and close exactly as there (a chunk is written once its data exceed the
    writer's ``chunk_threshold``); the index entries, their connection order and the chunk
    time ranges are the same.
    """
    records = [_ros1_records(s, c) for s, c in zip(streams, conn_ids, strict=True)]
    which, row = which[order], row[order]
    t_all = np.concatenate([s.t_log_ns for s in streams]).astype(np.int64)[order]
    conn = np.asarray(conn_ids, dtype=np.int64)[which]
    sizes = np.array([len(records[i][0]) for i in range(len(streams))], dtype=np.int64)[which]
    end = np.cumsum(sizes)  # bytes after each record, counted from the first
    threshold = writer.chunk_threshold
    first, n = 0, len(order)
    while first < n:
        chunk = writer.chunks[-1]
        base = chunk.data.tell() - (int(end[first - 1]) if first else 0)
        # the chunk closes after the first record that takes it past the threshold
        last = min(int(np.searchsorted(end, threshold - base, side="right")), n - 1)
        part = slice(first, last + 1)
        pos = base + np.concatenate([[end[first - 1] if first else 0], end[first:last]])
        c_part, t_part = conn[part], t_all[part]
        _, seen = np.unique(c_part, return_index=True)
        for cid in c_part[np.sort(seen)].tolist():  # connections in order of first appearance
            mine = c_part == cid
            chunk.connections[cid].extend(zip(t_part[mine].tolist(), pos[mine].tolist(), strict=True))
        chunk.start = min(int(t_part.min()), chunk.start)
        chunk.end = max(int(t_part.max()), chunk.end)
        chunk.data.write(
            b"".join(records[i][j] for i, j in zip(which[part].tolist(), row[part].tolist(), strict=True))
        )
        if chunk.data.tell() > threshold:
            writer.write_chunk(chunk)
        if tick is not None:
            for _ in range(first // 10_000, (last + 1) // 10_000):
                tick(10_000)
        first = last + 1
    if tick is not None:
        tick(n % 10_000)


def write_odometry(
    path: Path,
    t_ns: np.ndarray,
    t_log_ns: np.ndarray,
    floats: FloatArray,
    *,
    storage: str,
    topic: str = "/estwork/odometry",
    frame_id: str = "world",
    child_frame_id: str = "base_link",
) -> None:
    """Write one ``nav_msgs/Odometry`` topic as a ROS bag (the estimate, for rviz and Foxglove).

    Args:
        path: Output ``.bag`` (``ros1``), bag folder (``sqlite3``) or ``.mcap`` file (``mcap``).
        t_ns: ``header.stamp`` of each message [ns], shape (N,).
        t_log_ns: Log time of each message [ns] (when the estimate was available), shape (N,).
        floats: The message floats in the layout of ``SPECS["nav_msgs/msg/Odometry"]``,
            shape (N, n_floats).
        storage: ``ros1``, ``sqlite3`` or ``mcap``.
        topic: Topic name.
        frame_id: ``header.frame_id``: the frame of the pose (REP 105 ``odom``/``world``).
        child_frame_id: The frame of the twist (REP 105 ``base_link``).
    """
    cdr = storage != "ros1"
    rows = encode_bulk(
        SPECS[TRUTH_TYPE].layout, t_ns, floats, frame_id=frame_id, child_frame_id=child_frame_id, cdr=cdr
    )
    stream = _Stream(topic, TRUTH_TYPE, rows, np.asarray(t_log_ns, dtype=np.int64))
    _write_streams([stream], path, storage=storage, compress=False, tick=None)
