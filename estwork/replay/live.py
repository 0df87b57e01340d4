"""A filter behind a delay strategy, stepped live as a flight produces its events.

:class:`LiveEstimator` offers ``push_imu``, ``push_measurement`` and ``estimate``, the small
interface :class:`estwork.sim.closed_loop.OnlineEstimator` flies on.  It drives the same
:class:`~estwork.replay.stepper.Replayer` that :func:`estwork.replay.replay` drives over a
recorded log, so a closed-loop flight's online estimates equal a replay of the flight's
recorded log with the same filter, strategy, tuning and initial state.
"""

from __future__ import annotations

import bisect
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from estwork.filters.base import Estimate, Filter, ImuSample, Measurement
from estwork.filters.tuning import GateTuning
from estwork.oosm.gate import Gate
from estwork.oosm.registry import make_strategy
from estwork.replay.inputs import stamp_variances
from estwork.replay.recorders import Recorder
from estwork.replay.stepper import Replayer
from estwork.typing import FloatArray

__all__ = ["LiveEstimator"]


class LiveEstimator:
    """``filt`` behind the delay strategy ``strategy``, started at the first IMU sample.

    Args:
        filt: A fresh filter.
        strategy: A registered delay strategy (``naive``, ``drop``, ``reprocess`` …).
        x0: Initial state in the filter's layout, shape (n,).
        P0: Initial covariance, shape (m, m).
        gate: Innovation gate settings (off by default).
        strategy_options: Keyword options of the strategy (``horizon_s``, ``tolerance_s``).
        recorders: Who receives the online estimates, innovations and compensated states.
        stamp_jitter_s: The tuning's ``measurement.stamp_jitter_s``: each measurement gets the
            stamp variance of :func:`~estwork.replay.inputs.stamp_variances` from the
            measurements of its sensor received so far (as a replay of the recorded log
            gives it when they arrive in stamp order).
    """

    def __init__(
        self,
        filt: Filter,
        strategy: str,
        x0: FloatArray,
        P0: FloatArray,
        *,
        gate: GateTuning | None = None,
        strategy_options: Mapping[str, Any] | None = None,
        recorders: Sequence[Recorder] = (),
        stamp_jitter_s: float = 0.0,
    ) -> None:
        self.filt = filt
        self.strategy_name = strategy
        self.x0, self.P0 = x0, P0
        self.gate = gate or GateTuning()
        self.strategy_options = dict(strategy_options or {})
        self.recorders = tuple(recorders)
        self.replayer: Replayer | None = None
        self.before_start = 0
        """Measurements that arrived before the first IMU sample (never applied)."""
        self.delivered = 0
        """Measurements pushed, before the start or not."""
        self.stamp_jitter_s = stamp_jitter_s
        self._tracks: dict[int, tuple[list[int], list[FloatArray]]] = {}

    def push_imu(self, sample: ImuSample) -> None:
        """One IMU sample: the first starts the filter at its stamp, the others predict to theirs."""
        if self.replayer is None:
            self.filt.initialize(self.x0, self.P0, sample.t_ns)
            self.filt.predict(sample)  # inputs at t0, no step (as replay starts)
            strat = make_strategy(self.strategy_name, self.filt, Gate(self.gate), **self.strategy_options)
            self.replayer = Replayer(self.filt, strat, self.recorders)
            self.replayer.start(0)
            return
        self.replayer.push_imu(sample)

    def push_measurement(self, z: Measurement) -> None:
        """One measurement on its arrival (older than the start: counted as too late)."""
        self.delivered += 1
        if self.stamp_jitter_s > 0 and z.stamp_var is None:
            z = self._with_stamp_var(z)
        if self.replayer is None:
            self.before_start += 1
            return
        self.replayer.push_measurement(z)

    def _with_stamp_var(self, z: Measurement) -> Measurement:
        """``z`` with its stamp variance from its sensor's track so far (``z`` joins the track)."""
        stamps, positions = self._tracks.setdefault(0 if z.sensor is None else z.sensor.index, ([], []))
        at = bisect.bisect_right(stamps, z.t_ns)
        stamps.insert(at, z.t_ns)
        positions.insert(at, np.asarray(z.p_ws, dtype=np.float64))
        var = stamp_variances(np.array(stamps, np.int64), np.array(positions), None, self.stamp_jitter_s)
        return z._replace(stamp_var=var[at])

    def estimate(self) -> Estimate:
        """The current online estimate (what the controller has now)."""
        if self.replayer is None:
            return self.filt.estimate()
        return self.replayer.estimate()
