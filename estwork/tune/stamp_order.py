"""The log a likelihood is scored on: every measurement on time, where the strategy allows it.

A strategy whose updates are those of stamp-order processing (``reprocess`` up to
its horizon, :meth:`~estwork.oosm.base.Strategy.stamp_order_within_s`) gives the same
innovations, bit for bit, when every measurement arrives at its own stamp: it then
applies each one as the IMU passes its stamp and reruns nothing.  The tune scores
its points on that log (less than half the cost on EuRoC MH_01, whose Leica runs
0.135 s late at 20 Hz); replays that report states (the summary's before and after)
use the log as recorded.  The log is kept as it is where the condition does not hold:
a delay beyond the strategy's bound, measurements that overtake each other (the
innovation recorded for the one overtaken would then differ), or two measurements
with one stamp or one arrival time.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from estwork.io.log import Log
from estwork.oosm.base import StrategyOptions
from estwork.oosm.registry import STRATEGIES, strategy_options

__all__ = ["on_time_log"]


def on_time_log(log: Log, strategy: str, options: Mapping[str, Any] | StrategyOptions | None) -> Log:
    """``log`` with every pose stream's ``t_recv_ns`` set to its stamps, where that changes no update.

    Args:
        log: The log as recorded.
        strategy: Registered delay strategy.
        options: Its options (typed, as keywords, or None for the defaults).

    Returns:
        The on-time log, or ``log`` itself when the strategy's innovations depend on arrival
        (no bound, a delay beyond it, an arrival order other than the stamps', or a stamp or
        arrival time shared by two measurements).
    """
    entry = STRATEGIES.get(strategy)
    if entry is None:
        return log
    opts = options if isinstance(options, StrategyOptions) else strategy_options(strategy, options)
    bound_s = entry.cls.stamp_order_within_s(opts)
    streams = log.pose_streams
    if bound_s is None or not any(len(s.frame) for s in streams):
        return log
    stamps = np.concatenate([s.frame.index.to_numpy(dtype=np.int64) for s in streams])
    arrivals = np.concatenate([s.frame["t_recv_ns"].to_numpy(dtype=np.int64) for s in streams])
    if (arrivals - stamps).max() > bound_s * 1e9:
        return log
    by_arrival = np.argsort(arrivals, kind="stable")
    if np.any(np.diff(arrivals[by_arrival]) <= 0) or np.any(np.diff(stamps[by_arrival]) <= 0):
        return log  # overtaking, or ties whose order only the arrival sequence decides

    def on_time(frame: pd.DataFrame) -> pd.DataFrame:
        out = frame.copy()
        out["t_recv_ns"] = out.index.to_numpy(dtype=np.int64)
        return out

    extra = tuple(dataclasses.replace(s, frame=on_time(s.frame)) for s in log.extra_poses)
    return dataclasses.replace(log, pose=on_time(log.pose), extra_poses=extra)
