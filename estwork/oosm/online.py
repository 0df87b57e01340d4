"""A filter and a delay strategy stepped one event at a time (a closed-loop estimator).

:class:`StrategyEstimator` offers ``push_imu``, ``push_measurement`` and ``estimate``, the small
interface :class:`estwork.sim.closed_loop.OnlineEstimator` flies on.  It does what
:func:`estwork.replay.replay` does per event, in the same order, so a closed-loop flight's
online estimates equal a replay of the flight's recorded log with the same filter, strategy,
tuning and initial state.
"""

from __future__ import annotations

from estwork.filters.base import Estimate, Filter, ImuSample, Measurement
from estwork.filters.tuning import GateTuning
from estwork.oosm.gate import Gate
from estwork.oosm.strategies import Strategy, make_strategy
from estwork.typing import FloatArray

__all__ = ["StrategyEstimator"]


class StrategyEstimator:
    """``filt`` behind the delay strategy ``strategy``, started at the first IMU sample.

    Args:
        filt: A fresh filter.
        strategy: ``naive``, ``drop`` or ``reprocess``.
        x0: Initial state in the filter's layout, shape (n,).
        P0: Initial covariance, shape (m, m).
        gate: Innovation gate settings (off by default).
        strategy_options: Keyword options of the strategy (``horizon_s``, ``tolerance_s``).
    """

    def __init__(
        self,
        filt: Filter,
        strategy: str,
        x0: FloatArray,
        P0: FloatArray,
        *,
        gate: GateTuning | None = None,
        strategy_options: dict[str, float] | None = None,
    ) -> None:
        self.filt = filt
        self.x0, self.P0 = x0, P0
        self.strategy: Strategy = make_strategy(
            strategy, filt, Gate(gate or GateTuning()), **(strategy_options or {})
        )
        self.t0_ns: int | None = None

    def push_imu(self, sample: ImuSample) -> None:
        """One IMU sample: the first starts the filter at its stamp, the others predict to theirs."""
        if self.t0_ns is None:
            self.t0_ns = sample.t_ns
            self.filt.initialize(self.x0, self.P0, sample.t_ns)
            self.filt.predict(sample)  # inputs at t0, no step (as replay starts)
            return
        self.strategy.on_imu(sample)

    def push_measurement(self, z: Measurement) -> None:
        """One measurement on its arrival (older than the start: counted as too late)."""
        if self.t0_ns is None or z.t_ns < self.t0_ns:
            self.strategy.counts.too_late += 1
            return
        self.strategy.on_measurement(z)

    def estimate(self) -> Estimate:
        """The filter's current (online) estimate."""
        return self.filt.estimate()
