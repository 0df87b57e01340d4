"""The measurement model of each pose sensor of a log: lever arm, rotation and noise, resolved.

For every pose stream of a :class:`~estwork.io.log.Log` (``log.pose_streams``, the
first ``log.pose``), first match wins:

- lever arm ``p_bs`` / rotation ``q_bs``: the tuning's ``[[sensors]]`` table of that
  topic (``--lever-arm`` lands there, in the order of ``--pose-topic``); for the first
  sensor the top-level ``lever_arm_m`` / ``sensor_rotation_xyzw`` (which already went
  through ``--lever-arm`` > ``--config`` > the log's extrinsic); for a later sensor the
  log's extrinsic of its topic; else zero / identity;
- noise σ: the ``[[sensors]]`` table, else ``[measurement]``.
"""

from __future__ import annotations

import numpy as np

from estwork.errors import ConfigError
from estwork.filters.base import SensorModel
from estwork.filters.tuning import Tuning
from estwork.io.log import Log
from estwork.typing import FloatArray

__all__ = ["check_sensor_tables", "needs_models", "sensor_models", "sensor_offsets_ns"]


def _vector(values: tuple[float, ...] | None, default: tuple[float, ...]) -> FloatArray:
    return np.array(values if values else default, dtype=np.float64)


def sensor_models(log: Log, tuning: Tuning) -> tuple[SensorModel, ...]:
    """One :class:`SensorModel` per pose stream of ``log``, in its order.

    Args:
        log: The log (``pose_streams``: topics and the extrinsics the log states).
        tuning: The resolved tuning (``sensors`` tables, ``measurement``, lever arm).

    Returns:
        The models; ``index`` is the position in ``log.pose_streams``.
    """
    m = tuning.measurement
    models: list[SensorModel] = []
    for i, stream in enumerate(log.pose_streams):
        table = tuning.sensor(stream.topic)
        if table is not None and table.lever_arm_m:
            p_bs = _vector(table.lever_arm_m, (0.0, 0.0, 0.0))
        elif i == 0:
            p_bs = _vector(tuning.lever_arm_m, (0.0, 0.0, 0.0))
        else:
            p_bs = _vector(stream.p_bs, (0.0, 0.0, 0.0))
        if table is not None and table.sensor_rotation_xyzw:
            q_bs = _vector(table.sensor_rotation_xyzw, (0.0, 0.0, 0.0, 1.0))
        elif i == 0:
            q_bs = _vector(tuning.sensor_rotation_xyzw, (0.0, 0.0, 0.0, 1.0))
        else:
            q_bs = _vector(stream.q_bs, (0.0, 0.0, 0.0, 1.0))
        position_std_m = m.position_std_m
        orientation_std_rad = m.orientation_std_rad
        if table is not None and table.position_std_m is not None:
            position_std_m = table.position_std_m
        if table is not None and table.orientation_std_rad is not None:
            orientation_std_rad = table.orientation_std_rad
        models.append(
            SensorModel(
                index=i,
                name=stream.topic or f"pose{i}",
                p_bs=p_bs,
                q_bs=q_bs / np.linalg.norm(q_bs),
                position_std_m=position_std_m,
                orientation_std_rad=orientation_std_rad,
                use_message_covariance=m.use_message_covariance,
            )
        )
    return tuple(models)


def sensor_offsets_ns(log: Log, tuning: Tuning) -> tuple[int, ...]:
    """``[[sensors]] time_offset_s`` of each pose stream of ``log`` [ns] (0 where unset)."""
    out = []
    for stream in log.pose_streams:
        table = tuning.sensor(stream.topic)
        out.append(0 if table is None else round(table.time_offset_s * 1e9))
    return tuple(out)


def check_sensor_tables(log: Log, tuning: Tuning) -> None:
    """Refuse a ``[[sensors]]`` table whose topic is none of the log's pose streams (a typo would be ignored).

    Raises:
        ConfigError: The first such topic, with the log's pose topics.
    """
    topics = [stream.topic for stream in log.pose_streams]
    for table in tuning.sensors:
        if table.topic not in topics:
            msg = (
                f"{log.meta.source}: the tuning's [[sensors]] table names topic {table.topic!r}, which is no "
                f"pose stream of this replay (its pose topics: {', '.join(map(repr, topics)) or 'none'}); "
                "fix the topic, or load it with --pose-topic"
            )
            raise ConfigError(msg)


def needs_models(log: Log, tuning: Tuning) -> bool:
    """Whether the replay must attach sensor models: several pose sensors, or ``[[sensors]]`` tables."""
    return len(log.pose_streams) > 1 or bool(tuning.sensors)
