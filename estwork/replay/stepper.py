"""One replay step at a time: the loop body that ``replay()`` drives over sorted events and
``fly`` drives live (push an IMU sample, push a measurement, read the current estimate)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from estwork.filters.base import Estimate, Filter, ImuSample, Measurement
from estwork.filters.health import HealthMonitor
from estwork.oosm.base import Strategy, Update
from estwork.replay.recorders import Recorder

__all__ = ["Replayer"]

FLUSH_EVERY_STEPS = 512
"""Delay-compensated states are handed to the recorders every this many IMU steps."""


class Replayer:
    """Moves events through a strategy and a filter and hands the results to recorders.

    Args:
        filt: The filter, initialised at ``t0_ns`` (it may have taken the inputs at ``t0_ns``).
        strategy: The delay strategy driving ``filt``.
        recorders: Who receives online estimates, innovations and compensated states.
    """

    def __init__(self, filt: Filter, strategy: Strategy[Any], recorders: Sequence[Recorder]) -> None:
        self.filt = filt
        self.strategy = strategy
        self.recorders = tuple(recorders)
        self.t0_ns = filt.t_ns
        self.steps = 0
        self._k = -1
        self._estimate = filt.estimate()
        self.health = HealthMonitor(filt)

    def start(self, k: int = 0) -> Estimate:
        """Record the initial state as online estimate ``k`` (the IMU sample the filter starts at)."""
        est = self.filt.estimate()
        self._record(k, est)
        return est

    def push_imu(self, imu: ImuSample, k: int | None = None) -> Estimate:
        """Predict to ``imu.t_ns`` through the strategy and record the online estimate.

        Args:
            imu: The next IMU sample (stamp after the filter's time).
            k: Index of the sample (row of the online recorder); the next one when None.

        Returns:
            The online estimate after the step.

        Raises:
            FilterDivergedError: A health check failed (see :mod:`estwork.filters.health`).
        """
        k = self._k + 1 if k is None else k
        self._hand(self.strategy.on_imu(imu))
        self.steps += 1
        est = self.strategy.estimate()
        self.health.check_estimate(est, k)  # filters/health.py: finite, PD, plausible ranges
        self._record(k, est)
        if self.steps % FLUSH_EVERY_STEPS == 0:
            self.flush()
        return est

    def push_measurement(self, z: Measurement) -> None:
        """Hand an arriving measurement to the strategy (one stamped before the start is too late)."""
        if z.t_ns < self.t0_ns:
            self.strategy.counts.too_late += 1
            return
        self._hand(self.strategy.on_measurement(z))

    def estimate(self) -> Estimate:
        """The current online estimate (what a controller has now)."""
        return self._estimate

    @property
    def last_step(self) -> int:
        """Index of the last recorded online estimate (-1 before any)."""
        return self._k

    def flush(self) -> None:
        """Hand the compensated states that can no longer change to the recorders."""
        for est in self.strategy.finalized():
            for r in self.recorders:
                r.on_compensated(est)

    def finish(self) -> None:
        """End of the events: hand every remaining compensated state to the recorders."""
        for est in self.strategy.finish():
            for r in self.recorders:
                r.on_compensated(est)

    def _record(self, k: int, est: Estimate) -> None:
        self._k, self._estimate = k, est
        for r in self.recorders:
            r.on_online(k, est.t_ns, est.x, est.P)

    def _hand(self, updates: list[Update]) -> None:
        for z, innovation in updates:
            self.health.check_innovation(innovation, self._k, z.t_ns)
            for r in self.recorders:
                r.on_innovation(z, innovation)
