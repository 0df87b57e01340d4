"""Logs with several pose sensors: one :class:`Log` whose ``extra_poses`` carry the sensors after the first.

Each pose topic is read as :func:`~estwork.io.load.load` reads one (its own stamp
offset, its own extrinsic ``<topic>/extrinsic`` where the bag has one, the same
validation and cache), and the streams are joined: the first topic is ``log.pose``
(so everything that knows one sensor keeps working), the others follow in
``log.extra_poses`` in the order given.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from estwork.errors import DataError
from estwork.io.load import load
from estwork.io.log import Log, with_pose_streams

__all__ = ["load_sensors", "with_pose_streams"]


def load_sensors(
    path: str | Path,
    pose_topics: Sequence[str],
    *,
    pose_time_offsets_s: Sequence[float] = (),
    imu_topic: str | None = None,
    truth: str | Path | None = None,
    cache: bool = True,
    progress: bool = False,
) -> Log:
    """Load a log with the pose sensors ``pose_topics`` (one or more).

    Args:
        path: The log (any format :func:`~estwork.io.load.load` reads).
        pose_topics: Pose topics or EuRoC streams, the first becomes ``log.pose``.
        pose_time_offsets_s: Offset added to each sensor's stamps [s], one per topic,
            or empty (no offsets).
        imu_topic: IMU topic; found by type when None.
        truth: As for :func:`~estwork.io.load.load`.
        cache: Use the Parquet cache for bags.
        progress: Show a progress bar while decoding.

    Returns:
        The log, ``extra_poses`` holding the second and later sensors.

    Raises:
        DataError: No topic, a topic given twice, offsets that do not pair with the
            topics, a later topic that the log's truth is read from, or what loading a single
            topic raises (a topic that is not in the log names the pose topics that are).
    """
    topics = list(pose_topics)
    offsets = [float(v) for v in pose_time_offsets_s] or [0.0] * len(topics)
    if not topics:
        msg = f"{path}: load_sensors needs at least one pose topic"
        raise DataError(msg)
    if len(offsets) != len(topics):
        msg = (
            f"{len(offsets)} pose time offsets for {len(topics)} pose topics {topics}; give one "
            "--pose-time-offset per --pose-topic, in the same order"
        )
        raise DataError(msg)
    if len(set(topics)) != len(topics):
        msg = f"pose topic given twice in {topics}; give each sensor once"
        raise DataError(msg)
    logs = [
        load(
            path,
            imu_topic=imu_topic,
            pose_topic=topic,
            truth=truth,
            pose_time_offset_s=offset,
            cache=cache,
            progress=progress,
        )
        for topic, offset in zip(topics, offsets, strict=True)
    ]
    truth_topic = logs[0].meta.truth_topic
    if truth is None and truth_topic in topics[1:]:  # the first topic is never taken for the truth
        k = topics.index(truth_topic) + 1
        msg = (
            f"{path}: topic {truth_topic!r} is both the log's truth and pose sensor {k} (--pose-topic "
            f"number {k}): a sensor scored against itself says nothing; give the truth with --truth, "
            "or leave that --pose-topic out"
        )
        raise DataError(msg)
    return with_pose_streams(logs[0], [lg.pose_streams[0] for lg in logs[1:]])
