"""Several pose sensors on the command line: ``--pose-topic`` and its companions, repeated.

The i-th ``--pose-time-offset`` and ``--lever-arm`` belong to the i-th ``--pose-topic``;
each is given for no sensor or for every sensor (a single sensor may also be chosen by
type, with its offset and lever arm given once).  The first sensor's lever arm is the
tuning's ``lever_arm_m`` (as with one sensor); a later sensor's goes into its
``[[sensors]]`` table, above what ``--config`` and the log say.
"""

from __future__ import annotations

import argparse
import dataclasses
from typing import TYPE_CHECKING

from estwork.errors import ConfigError

if TYPE_CHECKING:
    from estwork.io.log import Log
    from estwork.replay.sources import ResolvedTuning

__all__ = ["apply_sensor_options", "lever_arms", "load_sensors_of_args", "pose_offsets", "pose_topics"]


def pose_topics(args: argparse.Namespace) -> list[str]:
    """The ``--pose-topic`` values in order (empty: found by type)."""
    value = getattr(args, "pose_topic", None)
    if value is None:
        return []
    return list(value) if isinstance(value, list) else [value]


def _count_message(option: str, given: int, topics: list[str]) -> str:
    return (
        f"{given} {option} for {len(topics)} --pose-topic {topics}; give one {option} per --pose-topic, "
        "in the same order, or none"
    )


def pose_offsets(args: argparse.Namespace) -> list[float | str]:
    """One ``--pose-time-offset`` per sensor (0 where none was given; ``auto`` only for one sensor).

    Raises:
        ConfigError: The count does not pair with ``--pose-topic``, or ``auto`` with several sensors.
    """
    topics = pose_topics(args)
    value = getattr(args, "pose_time_offset", None)
    given: list[float | str] = [] if value is None else (list(value) if isinstance(value, list) else [value])
    n = max(len(topics), 1)
    if not given:
        return [0.0] * n
    if len(given) != n:
        msg = _count_message("--pose-time-offset", len(given), topics)
        raise ConfigError(msg)
    if n > 1 and "auto" in given:
        msg = "--pose-time-offset auto estimates one pose sensor's offset; give seconds for each of several"
        raise ConfigError(msg)
    return given


def lever_arms(args: argparse.Namespace) -> list[tuple[float, float, float]]:
    """The ``--lever-arm`` values, one per sensor, or empty.

    Raises:
        ConfigError: The count does not pair with ``--pose-topic``.
    """
    value = getattr(args, "lever_arm", None)
    given = [] if value is None else (list(value) if isinstance(value, list) else [value])
    topics = pose_topics(args)
    if given and len(given) != max(len(topics), 1):
        msg = _count_message("--lever-arm", len(given), topics)
        raise ConfigError(msg)
    return given


def load_sensors_of_args(args: argparse.Namespace) -> Log:
    """Load ``args.log`` with every ``--pose-topic`` (offsets applied as each is loaded).

    Raises:
        ConfigError: Counts of ``--pose-time-offset`` / ``--lever-arm`` that do not pair.
        DataError: A topic that is not in the log (the message names those that are).
    """
    from estwork.cli import progress_enabled
    from estwork.io import load
    from estwork.io.multi import load_sensors

    topics = pose_topics(args)
    offsets = [0.0 if isinstance(v, str) else float(v) for v in pose_offsets(args)]  # auto: estimated later
    lever_arms(args)  # the count is checked before the work
    cache, progress = not args.no_cache, progress_enabled(args)
    if len(topics) <= 1:
        return load(
            args.log,
            imu_topic=args.imu_topic,
            pose_topic=topics[0] if topics else None,
            truth=args.truth,
            pose_time_offset_s=offsets[0],
            cache=cache,
            progress=progress,
        )
    return load_sensors(
        args.log,
        topics,
        pose_time_offsets_s=offsets,
        imu_topic=args.imu_topic,
        truth=args.truth,
        cache=cache,
        progress=progress,
    )


def apply_sensor_options(args: argparse.Namespace, log: Log, resolved: ResolvedTuning) -> ResolvedTuning:
    """The tuning with each later sensor's ``--lever-arm`` in its ``[[sensors]]`` table, and the
    provenance of every later sensor's lever arm (``sensor_lever_arm_m.<topic>``).

    Args:
        args: Parsed options.
        log: The loaded log (its pose streams, in ``--pose-topic`` order).
        resolved: The tuning as ``--config``, the log and the first ``--lever-arm`` made it.

    Returns:
        The tuning and provenance to run with (unchanged for one sensor).
    """
    from estwork.filters.tuning import SensorTuning
    from estwork.replay.sources import ResolvedTuning

    streams = log.pose_streams
    if len(streams) < 2:
        return resolved
    arms = lever_arms(args)
    tuning, provenance = resolved.tuning, dict(resolved.provenance)
    tables = {s.topic: s for s in tuning.sensors}
    for i, stream in enumerate(streams[1:], start=1):
        key = f"sensor_lever_arm_m.{stream.topic}"
        table = tables.get(stream.topic)
        if arms:
            arm = tuple(float(v) for v in arms[i])
            base = table if table is not None else SensorTuning(stream.topic)
            tables[stream.topic] = dataclasses.replace(base, lever_arm_m=arm)
            provenance[key] = "cli:--lever-arm"
        elif table is not None and table.lever_arm_m:
            provenance[key] = provenance.get("sensors", "config")
        elif stream.p_bs is not None:
            provenance[key] = f"data:{log.meta.source} ({stream.topic})"
        else:
            provenance[key] = "default (zero)"
    tuning = dataclasses.replace(tuning, sensors=tuple(tables.values()))
    return ResolvedTuning(tuning, provenance)
