"""Chi-square innovation gate that can never lock the filter out."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

from scipy.stats import chi2

from estwork.filters.base import Innovation
from estwork.filters.tuning import GateTuning

__all__ = ["Gate", "GateState"]


class GateState(NamedTuple):
    """What a gate's decisions depend on and what it counted (snapshotted with the filter)."""

    rejected: int
    readmitted: int
    run: int
    last_accept_ns: int | None


@dataclass
class Gate:
    """Gate thresholds per measurement size, and the re-admission rule (as PX4 resets).

    After ``max_rejections`` consecutive rejections, or when ``max_gap_s`` has passed
    since the last accepted update, the next measurement is admitted without a gate
    and counted in ``readmitted``; the strategy then widens the position and velocity
    covariance by the innovation first (as PX4 EKF2 resets a timed-out fusion), so
    that the filter follows the measurements again.
    """

    tuning: GateTuning
    rejected: int = 0
    readmitted: int = 0
    _run: int = 0
    _last_accept_ns: int | None = None
    _thresholds: dict[int, float] = field(default_factory=dict)
    _state: GateState | None = None  # the last snapshot, while nothing changed since

    def threshold(self, dim: int, t_ns: int) -> tuple[float | None, bool]:
        """The NIS bound for a ``dim``-dimensional measurement at ``t_ns``.

        Returns:
            ``(bound, readmit)``: a bound of None admits the measurement; ``readmit``
            says the gate had locked the filter out and releases it now.
        """
        if not self.tuning.enabled:
            return None, False
        self._state = None
        last = self._last_accept_ns
        stale = last is not None and (t_ns - last) * 1e-9 > self.tuning.max_gap_s
        if self._run >= self.tuning.max_rejections or (stale and self._run > 0):
            self.readmitted += 1
            self._run = 0
            return None, True
        if dim not in self._thresholds:
            self._thresholds[dim] = float(chi2.ppf(self.tuning.probability, dim))
        return self._thresholds[dim], False

    def record(self, innovation: Innovation) -> None:
        """Count an update's outcome."""
        self._state = None
        if innovation.accepted:
            self._run = 0
            self._last_accept_ns = innovation.t_ns
        else:
            self._run += 1
            self.rejected += 1
            if self._last_accept_ns is None:
                self._last_accept_ns = innovation.t_ns

    def snapshot(self) -> GateState:
        """The gate's state, to rewind it with the filter (``reprocess``)."""
        if self._state is None:
            self._state = GateState(self.rejected, self.readmitted, self._run, self._last_accept_ns)
        return self._state

    def restore(self, state: GateState) -> None:
        """Go back to a :meth:`snapshot`."""
        self._state = state
        self.rejected, self.readmitted = state.rejected, state.readmitted
        self._run, self._last_accept_ns = state.run, state.last_accept_ns
