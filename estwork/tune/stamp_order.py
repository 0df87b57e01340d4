"""The log a likelihood is scored on: every measurement on time, where the strategy allows it.

A strategy whose innovations are those of stamp-order processing (``reprocess`` up to
its horizon, :meth:`~estwork.oosm.base.Strategy.stamp_order_within_s`) gives the same
innovations when every measurement arrives at its own stamp: it then applies each one
as the IMU passes its stamp and reruns nothing.  With the filterpy backend the
likelihood is the same bit for bit; the compiled ``ekf`` carries late corrections
through its history instead of re-running them, which agrees to rounding.  The tune
scores its points on that log (less than half the cost on EuRoC MH_01, whose Leica runs
0.135 s late at 20 Hz); replays that report states (the summary's before and after)
use the log as recorded.

The log is kept as it is where the condition does not hold: a measurement that the
filter would see more than the bound behind its own time (the newest IMU stamp that
has arrived, which runs ahead of the arrival clock where IMU samples are delivered
before their stamps), measurements that overtake each other (the innovation recorded
for the one overtaken would then differ), or two measurements with one stamp or one
arrival time.  Stamps are those the replay uses (``[[sensors]] time_offset_s`` added).
The online states differ between the two logs (on time they are the compensated
ones), so a point whose replay diverges on one log may not on the other; both score
the divergence penalty where they do.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from estwork.filters.tuning import Tuning
from estwork.io.log import Log
from estwork.oosm.base import StrategyOptions
from estwork.oosm.registry import STRATEGIES, strategy_options
from estwork.replay.sensors import sensor_offsets_ns

__all__ = ["on_time_log"]


def _filter_times_ns(log: Log, arrivals_ns: np.ndarray) -> np.ndarray:
    """The filter's time when each measurement arrives: the newest IMU stamp arrived by then (IMU
    first on ties), or the first IMU stamp where none has; shape as ``arrivals_ns``."""
    imu_t = log.imu.index.to_numpy(dtype=np.int64)
    imu_recv = log.imu["t_recv_ns"].to_numpy(dtype=np.int64)
    order = np.argsort(imu_recv, kind="stable")
    newest = np.maximum.accumulate(imu_t[order])
    k = np.searchsorted(imu_recv[order], arrivals_ns, side="right") - 1
    return np.where(k >= 0, newest[np.maximum(k, 0)], imu_t.min())


def on_time_log(
    log: Log, tuning: Tuning, strategy: str, options: Mapping[str, Any] | StrategyOptions | None
) -> Log:
    """``log`` with every pose stream's ``t_recv_ns`` set to its stamps, where that changes no innovation.

    Args:
        log: The log as recorded.
        tuning: The tuning it is replayed with (its ``[[sensors]]`` stamp offsets).
        strategy: Registered delay strategy.
        options: Its options (typed, as keywords, or None for the defaults).

    Returns:
        The on-time log, or ``log`` itself when the strategy's innovations depend on arrival
        (no bound, a measurement more than the bound behind the filter, an arrival order other
        than the stamps', or a stamp or arrival time shared by two measurements).
    """
    entry = STRATEGIES.get(strategy)
    if entry is None or not len(log.imu):
        return log
    opts = options if isinstance(options, StrategyOptions) else strategy_options(strategy, options)
    bound_s = entry.cls.stamp_order_within_s(opts)
    streams = log.pose_streams
    if bound_s is None or not any(len(s.frame) for s in streams):
        return log
    offsets = sensor_offsets_ns(log, tuning)
    stamps = np.concatenate(
        [s.frame.index.to_numpy(dtype=np.int64) + off for s, off in zip(streams, offsets, strict=True)]
    )
    arrivals = np.concatenate([s.frame["t_recv_ns"].to_numpy(dtype=np.int64) for s in streams])
    if (_filter_times_ns(log, arrivals) - stamps).max() > round(bound_s * 1e9):
        return log
    by_arrival = np.argsort(arrivals, kind="stable")
    if np.any(np.diff(arrivals[by_arrival]) <= 0) or np.any(np.diff(stamps[by_arrival]) <= 0):
        return log  # overtaking, or ties whose order only the arrival sequence decides

    def on_time(frame: pd.DataFrame, offset_ns: int) -> pd.DataFrame:
        out = frame.copy()
        out["t_recv_ns"] = out.index.to_numpy(dtype=np.int64) + offset_ns
        return out

    first = on_time(log.pose, offsets[0])
    extra = tuple(
        dataclasses.replace(s, frame=on_time(s.frame, off))
        for s, off in zip(log.extra_poses, offsets[1:], strict=True)
    )
    return dataclasses.replace(log, pose=first, extra_poses=extra)
