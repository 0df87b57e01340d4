"""Writing a Log as a ROS 1 bag, a ROS 2 bag (sqlite3 or MCAP) or a bare MCAP file."""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from estwork.conventions import QUAT_COLUMNS, rotate_batch
from estwork.io.bag import _COV_DIAG, BIAS_TYPE, EXTRINSIC_TYPE, IMU_TYPE
from estwork.io.rosmsg import LAYOUTS, encode_bulk
from estwork.io.schema import POSE_VAR_COLUMNS

__all__ = ["write_bag"]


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


def _pose_floats(pose: pd.DataFrame, msgtype: str) -> np.ndarray:
    layout = LAYOUTS[msgtype]
    f = np.zeros((len(pose), layout.n_floats))
    f[:, 0:3] = pose[["px", "py", "pz"]].to_numpy()
    if "qw" in pose.columns:
        f[:, 3:7] = pose[list(QUAT_COLUMNS)].to_numpy()
    if msgtype == "geometry_msgs/msg/PoseWithCovarianceStamped":
        for k, name in zip(_COV_DIAG, POSE_VAR_COLUMNS, strict=False):
            if name in pose.columns:
                f[:, 7 + k] = pose[name].to_numpy()
    return f


def _imu_floats(imu: pd.DataFrame) -> np.ndarray:
    f = np.zeros((len(imu), LAYOUTS[IMU_TYPE].n_floats))
    if "qw" in imu.columns:
        f[:, 0:4] = imu[list(QUAT_COLUMNS)].to_numpy()
    else:
        f[:, 4] = -1.0  # REP 145: orientation not reported
    f[:, 13:16] = imu[["wx", "wy", "wz"]].to_numpy()
    f[:, 25:28] = imu[["ax", "ay", "az"]].to_numpy()
    return f


def _truth_floats(truth: pd.DataFrame) -> np.ndarray:
    f = np.zeros((len(truth), LAYOUTS["nav_msgs/msg/Odometry"].n_floats))
    q = truth[list(QUAT_COLUMNS)].to_numpy()
    f[:, 0:3] = truth[["px", "py", "pz"]].to_numpy()
    f[:, 3:7] = q
    if len(truth):
        f[:, 43:46] = rotate_batch(q, truth[["vx", "vy", "vz"]].to_numpy(), inverse=True)
    if "wx" in truth.columns:
        f[:, 46:49] = truth[["wx", "wy", "wz"]].to_numpy()
    return f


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
    when known, as one ``TransformStamped`` on ``<pose>/extrinsic``.  Log time is
    ``t_recv_ns`` (truth: ``t_ns``).

    Args:
        log: The :class:`~estwork.io.log.Log`.
        path: Output ``.bag`` file (``ros1``), bag folder (``sqlite3``, ``mcap``) or a
            ``.mcap`` file (``mcap``: a bare MCAP file).
        storage: ``ros1``, ``sqlite3`` or ``mcap``.
        compress: Compress chunks (ROS 1: bz2; MCAP: zstd; sqlite3: not supported).
        tick: Progress callback, called with message counts.
    """
    from rosbags.typesys import Stores, get_typestore

    cdr = storage != "ros1"
    typestore = get_typestore(Stores.ROS2_HUMBLE if cdr else Stores.ROS1_NOETIC)
    meta = log.meta
    frames = meta.frame_ids
    world = frames.get("world", "world")
    streams: list[_Stream] = []
    if len(log.imu):
        rows = encode_bulk(
            LAYOUTS[IMU_TYPE],
            log.imu.index.to_numpy(),
            _imu_floats(log.imu),
            frame_id=frames.get("imu", "imu"),
            cdr=cdr,
        )
        streams.append(
            _Stream(_topic_name(meta.imu_topic, "/imu"), IMU_TYPE, rows, log.imu["t_recv_ns"].to_numpy())
        )
    if len(log.pose):
        original = meta.msgtypes.get(meta.pose_topic, "")
        msgtype = _ros_pose_type(log.pose, original)
        rows = encode_bulk(
            LAYOUTS[msgtype],
            log.pose.index.to_numpy(),
            _pose_floats(log.pose, msgtype),
            frame_id=frames.get("pose", world),
            child_frame_id=frames.get("pose_child", "sensor"),
            cdr=cdr,
        )
        streams.append(
            _Stream(
                _topic_name(meta.pose_topic, "/pose"),
                msgtype,
                rows,
                log.pose["t_recv_ns"].to_numpy(),
            )
        )
    if log.truth is not None and len(log.truth):
        topic = meta.truth_topic if meta.truth_topic.startswith("/") else "/ground_truth/odometry"
        t_ns = log.truth.index.to_numpy()
        rows = encode_bulk(
            LAYOUTS["nav_msgs/msg/Odometry"],
            t_ns,
            _truth_floats(log.truth),
            frame_id=frames.get("truth", world),
            child_frame_id=frames.get("truth_child", "body"),
            cdr=cdr,
        )
        streams.append(_Stream(topic, "nav_msgs/msg/Odometry", rows, t_ns))
        rows = encode_bulk(
            LAYOUTS[BIAS_TYPE],
            t_ns,
            log.truth[["vx", "vy", "vz"]].to_numpy(),
            frame_id=frames.get("truth", world),
            cdr=cdr,
        )
        streams.append(_Stream(f"{topic}/velocity", BIAS_TYPE, rows, t_ns))
        for key, prefix in (("accel", "ba"), ("gyro", "bg")):
            names = [f"{prefix}{a}" for a in "xyz"]
            if all(n in log.truth.columns for n in names):
                rows = encode_bulk(
                    LAYOUTS[BIAS_TYPE],
                    t_ns,
                    log.truth[names].to_numpy(),
                    frame_id=frames.get("truth_child", "body"),
                    cdr=cdr,
                )
                streams.append(_Stream(f"{topic}/bias_{key}", BIAS_TYPE, rows, t_ns))
    if meta.p_bs is not None and len(log.pose):
        q_bs = meta.q_bs if meta.q_bs is not None else (0.0, 0.0, 0.0, 1.0)
        rows = encode_bulk(
            LAYOUTS[EXTRINSIC_TYPE],
            log.pose.index.to_numpy()[:1],
            np.array([[*meta.p_bs, *q_bs]]),
            frame_id=frames.get("imu", "imu"),
            child_frame_id=frames.get("pose_child", "sensor"),
            cdr=cdr,
        )
        pose_topic = _topic_name(meta.pose_topic, "/pose")
        streams.append(
            _Stream(f"{pose_topic}/extrinsic", EXTRINSIC_TYPE, rows, log.pose["t_recv_ns"].to_numpy()[:1])
        )
    _write_streams(streams, path, storage=storage, typestore=typestore, compress=compress, tick=tick)


def _write_streams(
    streams: list[_Stream],
    path: Path,
    *,
    storage: str,
    typestore: Any,
    compress: bool,
    tick: Callable[[int], None] | None,
) -> None:
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2

    bare_mcap = storage == "mcap" and path.suffix == ".mcap"
    tmpdir = Path(tempfile.mkdtemp(prefix=".estwork-", dir=path.parent))
    try:
        target = tmpdir / (path.name if not bare_mcap else path.stem)
        if storage == "ros1":
            writer: Any = Writer1(target)
            if compress:
                writer.set_compression(Writer1.CompressionFormat.BZ2)
        else:
            from rosbags.rosbag2 import CompressionFormat, CompressionMode

            plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
            writer = Writer2(target, version=9, storage_plugin=plugin)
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
            conns = [writer.add_connection(s.topic, s.msgtype, typestore=typestore) for s in streams]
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
        if bare_mcap:
            produced = target / f"{target.name}.mcap"
            os.replace(produced, path)
        else:
            os.replace(target, path)
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)
