"""Kernel inputs made the way the replay engine makes its own (first step, x0, P0, truth)."""

from __future__ import annotations

import numpy as np

from estwork.fast.api import FastInputs
from estwork.fast.prepare import inputs_from_log
from estwork.filters import make_filter
from estwork.filters.tuning import Tuning
from estwork.io import Log
from estwork.replay.init import initial_covariance, initial_state


def engine_inputs(log: Log, filter_name: str, tuning: Tuning, init: str | None) -> FastInputs:
    """``FastInputs`` with the initial state and start index of ``estwork.replay.replay``."""
    filt = make_filter(filter_name, tuning)
    t_imu = log.imu.index.to_numpy()
    first = 0
    if init == "truth" and log.truth is not None and len(log.truth) and log.truth.index[0] > t_imu[0]:
        first = int(np.searchsorted(t_imu, log.truth.index[0]))
    t0 = int(t_imu[first])
    x0 = initial_state(filt, log, tuning, init, t0)
    P0 = initial_covariance(filt, tuning)
    return inputs_from_log(log, first=first, x0=x0, P0=P0)
