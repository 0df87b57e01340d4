"""One replay step at a time: the loop body that ``replay()`` drives over sorted events and
``fly`` drives live (push an IMU sample, push a measurement, read the current estimate).

Two ways to watch the filter's health (:mod:`estwork.filters.health`):

- live (``check_every=1``, what a flight needs): every online estimate is checked and handed
  to the recorders as it is produced;
- batch (``check_every=N``, what a replay over a recorded log uses): the online states are
  written into a preallocated block of ``N`` rows, and every ``N`` steps the block is checked
  at once (:meth:`~estwork.filters.health.HealthMonitor.check_block`, which names the first
  failing step exactly) and handed to the recorders (``on_online_block`` where a recorder has
  it, else ``on_online`` per row).  A failure is found up to ``N - 1`` steps late; the replay
  then runs again in live mode, which stops at the failing step itself with everything as
  it was then (:func:`estwork.replay.backends.run_filterpy`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from estwork.filters.base import Estimate, Filter, ImuSample, Measurement
from estwork.filters.health import HealthMonitor
from estwork.oosm.base import Strategy, Update
from estwork.replay.recorders import Recorder
from estwork.typing import FloatArray

__all__ = ["BATCH_CHECK_EVERY", "Replayer"]

FLUSH_EVERY_STEPS = 512
"""Delay-compensated states are handed to the recorders every this many IMU steps."""

BATCH_CHECK_EVERY = 1024
"""Steps per block in batch mode: health checks and recorders see the online states this often."""


class Replayer:
    """Moves events through a strategy and a filter and hands the results to recorders.

    Args:
        filt: The filter, initialised at ``t0_ns`` (it may have taken the inputs at ``t0_ns``).
        strategy: The delay strategy driving ``filt``.
        recorders: Who receives online estimates, innovations and compensated states.
        check_every: 1: check and record every online estimate as it comes (live);
            ``N > 1``: in blocks of ``N`` steps (batch; see the module docstring).
    """

    def __init__(
        self,
        filt: Filter,
        strategy: Strategy[Any],
        recorders: Sequence[Recorder],
        *,
        check_every: int = 1,
    ) -> None:
        self.filt = filt
        self.strategy = strategy
        self.recorders = tuple(recorders)
        self.t0_ns = filt.t_ns
        self.steps = 0
        self._k = -1
        first = filt.estimate()
        self._estimate = first
        self.health = HealthMonitor(filt)
        self.check_every = max(int(check_every), 1)
        self._n = 0
        self._on_imu = strategy.on_imu
        # a strategy whose IMU step only predicts the filter (naive, drop): called without it
        self._plain = type(strategy).on_imu is Strategy.on_imu
        self._predict = filt.predict
        self._online = strategy.online_view
        self._batch = self.check_every > 1
        # fresh online arrays are kept by reference until the block is drained, else copied in
        self._refs = self._batch and strategy.online_arrays_fresh
        self._ks: list[int] = []
        self._ts: list[int] = []
        self._xs: list[FloatArray] = []
        self._Ps: list[FloatArray] = []
        if self._batch and not self._refs:
            self._x = np.empty((self.check_every, len(first.x)))
            self._P = np.empty((self.check_every, *first.P.shape))

    def start(self, k: int = 0) -> Estimate:
        """Record the initial state as online estimate ``k`` (the IMU sample the filter starts at)."""
        est = self.filt.estimate()
        self._record(k, est)
        return est

    def push_imu(self, imu: ImuSample, k: int | None = None) -> Estimate | None:
        """Predict to ``imu.t_ns`` through the strategy and record the online estimate.

        Args:
            imu: The next IMU sample (stamp after the filter's time).
            k: Index of the sample (row of the online recorder); the next one when None.

        Returns:
            The online estimate after the step (live mode); None in batch mode
            (:meth:`estimate` gives it).

        Raises:
            FilterDivergedError: A health check failed (see :mod:`estwork.filters.health`).
        """
        k = self._k + 1 if k is None else k
        if self._plain:
            if imu.t_ns > self.filt.t_ns:
                self._predict(imu)
        else:
            updates = self._on_imu(imu)
            if updates:
                self._hand(updates)
        self.steps += 1
        est = None
        if self._batch:
            t_ns, x, P = self._online()
            r = self._n
            if self._refs:
                self._xs.append(x)
                self._Ps.append(P)
            else:
                self._x[r] = x
                self._P[r] = P
            self._ks.append(k)
            self._ts.append(t_ns)
            self._k = k
            self._n = r + 1
            if r + 1 == self.check_every:
                self.drain()
        else:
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
        """The current online estimate (what a controller has now): the last recorded one."""
        if self._n:
            r = self._n - 1
            if self._refs:
                return Estimate(self._ts[r], self._xs[r].copy(), self._Ps[r].copy())
            return Estimate(self._ts[r], self._x[r].copy(), self._P[r].copy())
        return self._estimate

    @property
    def last_step(self) -> int:
        """Index of the last recorded online estimate (-1 before any)."""
        return self._k

    def drain(self) -> None:
        """Batch mode: check the block of online states recorded since the last drain, hand it on.

        Raises:
            FilterDivergedError: A health check failed at a step of the block.
        """
        n = self._n
        if not n:
            return
        ks, ts = self._ks, self._ts
        if self._refs:
            # one concatenation (a fraction of np.array's cost on a list of small arrays)
            P0 = self._Ps[0]
            x = np.concatenate(self._xs).reshape(n, -1)
            P = np.concatenate(self._Ps).reshape(n, *P0.shape)
        else:
            x, P = self._x[:n], self._P[:n]
        self.health.check_block(ks, ts, x, P)
        for rec in self.recorders:
            block = getattr(rec, "on_online_block", None)
            if block is not None:
                block(ks, ts, x, P)
            else:
                for r in range(n):
                    rec.on_online(ks[r], ts[r], x[r], P[r])
        self._estimate = Estimate(ts[-1], x[-1].copy(), P[-1].copy())
        self._n = 0
        self._ks, self._ts, self._xs, self._Ps = [], [], [], []

    def flush(self) -> None:
        """Hand the compensated states that can no longer change to the recorders."""
        self._hand_compensated(self.strategy.finalized())

    def finish(self) -> None:
        """End of the events: hand every remaining online and compensated state to the recorders."""
        if self.check_every > 1:
            self.drain()
        self._hand(self.strategy.on_end())
        self._hand_compensated(self.strategy.finish())

    def _hand_compensated(self, estimates: list[Estimate]) -> None:
        """Compensated states to every recorder, as a list where it takes one (``on_compensated_block``)."""
        if not estimates:
            return
        for rec in self.recorders:
            block = getattr(rec, "on_compensated_block", None)
            if block is not None:
                block(estimates)
            else:
                for est in estimates:
                    rec.on_compensated(est)

    def _record(self, k: int, est: Estimate) -> None:
        self._k, self._estimate = k, est
        for r in self.recorders:
            r.on_online(k, est.t_ns, est.x, est.P)

    def _hand(self, updates: list[Update]) -> None:
        for z, innovation in updates:
            self.health.check_innovation(innovation, self._k, z.t_ns)
            for r in self.recorders:
                r.on_innovation(z, innovation)
