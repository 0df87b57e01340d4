"""The canonical in-memory log: :class:`Log` and its metadata."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import pandas as pd

from estwork.errors import DataError

__all__ = ["STANDARD_TOPICS", "Log", "LogMeta", "PoseStream", "generated_meta", "with_pose_streams"]


@dataclass(frozen=True, slots=True)
class LogMeta:
    """Where a log came from and what the loader knows about its frames.

    Attributes:
        source: Path of the input (file or folder), as given.
        sha256: Hex digest of the input's content ("" when not computed).
        format: Detected format (``ros1``, ``ros2-sqlite3``, ``ros2-mcap``, ``mcap``,
            ``euroc``, ``tum``, ``csv``, ``parquet``, ``sim``).
        imu_topic: Topic or EuRoC stream of the IMU ("" when absent).
        pose_topic: Topic or EuRoC stream of the pose sensor ("" when absent).
        truth_topic: Topic, stream or file of the ground truth ("" when absent).
        msgtypes: Message type (or stream kind) of each stream, by topic.
        frame_ids: Frame ids by stream (``imu``, ``pose``, ``pose_child``, ``truth``,
            ``truth_child``, ``world``) where the source names them.
        p_bs: Sensor origin in the body frame [m], shape (3,), or None when unknown.
        q_bs: Sensor orientation in the body frame (x,y,z,w), or None when unknown.
        pose_time_offset_s: Offset already added to every pose stamp at load [s].
        extra: Anything else the loader could not map (plain JSON-able values).
    """

    source: str = ""
    sha256: str = ""
    format: str = ""
    imu_topic: str = ""
    pose_topic: str = ""
    truth_topic: str = ""
    msgtypes: dict[str, str] = field(default_factory=dict)
    frame_ids: dict[str, str] = field(default_factory=dict)
    p_bs: tuple[float, float, float] | None = None
    q_bs: tuple[float, float, float, float] | None = None
    pose_time_offset_s: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)


STANDARD_TOPICS = {
    "/imu": "sensor_msgs/msg/Imu",
    "/pose": "geometry_msgs/msg/PoseStamped",
    "/ground_truth/odometry": "nav_msgs/msg/Odometry",
}
"""Topics and types of the logs estwork generates (synthetic flights, the simulator)."""


def generated_meta(source: str, fmt: str, **fields: Any) -> LogMeta:
    """LogMeta of a generated log on :data:`STANDARD_TOPICS` (``fields`` fill the rest)."""
    return LogMeta(
        source=source,
        format=fmt,
        imu_topic="/imu",
        pose_topic="/pose",
        truth_topic="/ground_truth/odometry",
        msgtypes=dict(STANDARD_TOPICS),
        **fields,
    )


@dataclass(frozen=True, slots=True)
class PoseStream:
    """One pose or position sensor's stream, with what the log says about it.

    Attributes:
        topic: Topic or EuRoC stream.
        frame: The stream in the ``pose`` schema (index ``t_ns``, ``t_recv_ns``, ``px …``,
            optional ``qx … qw`` and ``var_*``).
        msgtype: Message type ("" when unknown).
        p_bs: Sensor origin in the body [m], or None when the log does not say.
        q_bs: Sensor orientation in the body (x, y, z, w), or None.
        time_offset_s: Offset already added to every stamp at load [s].
    """

    topic: str
    frame: pd.DataFrame
    msgtype: str = ""
    p_bs: tuple[float, float, float] | None = None
    q_bs: tuple[float, float, float, float] | None = None
    time_offset_s: float = 0.0

    @property
    def has_orientation(self) -> bool:
        """Whether the stream is a full 6-DoF pose (not position only)."""
        return "qw" in self.frame.columns


@dataclass(frozen=True, slots=True)
class Log:
    """IMU, pose and optional truth streams in the canonical schema (DESIGN §2).

    Every frame is indexed by ``t_ns`` (int64 measurement stamp, strictly
    increasing) and holds float64 columns, plus int64 ``t_recv_ns`` (arrival) in
    ``imu`` and ``pose``.  A stream a source does not have is an empty frame with
    the required columns.

    Attributes:
        imu: Columns ``t_recv_ns, wx, wy, wz`` [rad/s], ``ax, ay, az`` [m/s²],
            optional ``qx, qy, qz, qw`` (R_wb reported by the IMU).
        pose: Columns ``t_recv_ns, px, py, pz`` [m] of the sensor in world,
            optional ``qx, qy, qz, qw`` (R_ws) and ``var_px … var_rz`` [m², rad²].
        truth: Columns ``px … pz, vx … vz, qx … qw`` of the body, optional
            ``wx wy wz``, ``bax bay baz``, ``bgx bgy bgz``; None when absent.
        meta: Source and frame information.
        extra_poses: Further pose sensors of the same log, after the first (``pose``,
            ``meta.pose_topic``); empty for a log with one pose sensor.
    """

    imu: pd.DataFrame
    pose: pd.DataFrame
    truth: pd.DataFrame | None = None
    meta: LogMeta = field(default_factory=LogMeta)
    extra_poses: tuple[PoseStream, ...] = ()

    @property
    def pose_streams(self) -> tuple[PoseStream, ...]:
        """Every pose sensor, the first (``pose``) first."""
        m = self.meta
        first = PoseStream(
            m.pose_topic, self.pose, m.msgtypes.get(m.pose_topic, ""), m.p_bs, m.q_bs, m.pose_time_offset_s
        )
        return (first, *self.extra_poses)

    @property
    def poses(self) -> dict[str, pd.DataFrame]:
        """Every pose sensor's frame by topic, the first first."""
        return {s.topic: s.frame for s in self.pose_streams}

    @property
    def has_orientation(self) -> bool:
        """Whether the IMU stream reports an orientation (pseudo-AHRS)."""
        return "qw" in self.imu.columns

    @property
    def pose_has_orientation(self) -> bool:
        """Whether the pose stream is a full 6-DoF pose (not position only)."""
        return "qw" in self.pose.columns


def with_pose_streams(log: Log, extra: Sequence[PoseStream]) -> Log:
    """``log`` with further pose sensors (after its own ``pose``); their types join ``meta.msgtypes``.

    Raises:
        DataError: A sensor's topic is already one of the log's pose sensors.
    """
    have = [s.topic for s in log.pose_streams]
    for stream in extra:
        if stream.topic in have:
            msg = f"pose topic {stream.topic!r} is already a sensor of {log.meta.source}; have {have}"
            raise DataError(msg)
        have.append(stream.topic)
    msgtypes = dict(log.meta.msgtypes) | {s.topic: s.msgtype for s in extra if s.msgtype}
    meta = dataclasses.replace(log.meta, msgtypes=msgtypes)
    return dataclasses.replace(log, meta=meta, extra_poses=(*log.extra_poses, *extra))
