"""What every delay strategy shares: the gate in front of the filter, counts, the restorable state."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar, Generic, NamedTuple, TypeVar

import numpy as np

from estwork.filters.base import Estimate, Filter, ImuSample, Innovation, Measurement, Snapshot
from estwork.filters.layout import POSITION, VELOCITY
from estwork.oosm.gate import Gate, GateState
from estwork.typing import FloatArray

__all__ = [
    "Counts",
    "NoOptions",
    "Outcome",
    "Strategy",
    "StrategyOptions",
    "StrategyState",
    "widen_covariance",
    "widening",
]


@dataclass(frozen=True, slots=True)
class StrategyOptions:
    """Base of the typed options of a strategy (one frozen dataclass per strategy)."""


@dataclass(frozen=True, slots=True)
class NoOptions(StrategyOptions):
    """A strategy that takes no options."""


OptionsT = TypeVar("OptionsT", bound=StrategyOptions)


@dataclass
class Counts:
    """What happened to the measurements.

    ``applied`` and ``gated`` are decisions (rewound and made again by ``reprocess``,
    so they count the final ones); the rest count events.
    """

    applied: int = 0
    gated: int = 0
    dropped: int = 0
    too_late: int = 0
    reprocessed_steps: int = 0


class StrategyState(NamedTuple):
    """Everything a rewind must restore: the filter, the gate, and the decision counts."""

    filt: Snapshot
    gate: GateState
    applied: int
    gated: int


class Outcome(NamedTuple):
    """One update through the gate.

    Attributes:
        innovation: What the update saw (``accepted`` False when gated).
        readmitted: Whether the gate released a locked-out filter with this measurement
            (the covariance was widened first).
    """

    innovation: Innovation
    readmitted: bool


Update = tuple[Measurement, Innovation]
"""A measurement and the innovation of its update, as a strategy hands them to the replay."""


class Strategy(Generic[OptionsT]):
    """Base: feeds IMU samples and measurements to a filter through the gate.

    Both ``on_imu`` and ``on_measurement`` return the ``(measurement, innovation)``
    pairs of the updates they made on the way (empty when a measurement was dropped,
    deferred or too late).  A strategy that also gives delay-compensated states sets
    ``produces_compensated`` and hands them out through ``finalized``/``finish``.  One whose
    steps run compiled code names it in ``compiled_parts`` (what numba compiles on its first
    use with a filter on this machine, for the CLI's one-time notice).

    Args:
        filt: An initialised filter.
        gate: The innovation gate (its state belongs to the run).
        options: The strategy's own options (its registered options type).
    """

    name: ClassVar[str] = ""
    produces_compensated: ClassVar[bool] = False
    compiled_parts: ClassVar[str] = ""

    def __init__(self, filt: Filter, gate: Gate, options: OptionsT) -> None:
        self.filt = filt
        self.gate = gate
        self.options = options
        self.counts = Counts()
        view: Callable[[], tuple[int, FloatArray, FloatArray]] | None = getattr(filt, "estimate_arrays", None)
        cls = type(self)
        own = cls.estimate is not Strategy.estimate  # an output predictor of its own
        # a subclass that overrides online_arrays (or its arrays) is asked through it, never bypassed
        custom = cls.online_arrays is not Strategy.online_arrays
        own = own or custom or cls._estimate_arrays is not Strategy._estimate_arrays
        self._online_default: Callable[[], tuple[int, FloatArray, FloatArray]] = (
            self._estimate_arrays if own or view is None else view
        )
        self.online_view: Callable[[], tuple[int, FloatArray, FloatArray]] = (
            self.online_arrays if custom else self._online_default
        )
        """What :meth:`online_arrays` returns, to call directly (a loop's step)."""
        # whether online_arrays hands out arrays nobody writes again (the filter makes new ones)
        self.online_arrays_fresh: bool = (
            not own and view is not None and bool(getattr(filt, "fresh_estimate_arrays", False))
        )

    @classmethod
    def stamp_order_within_s(cls, options: OptionsT) -> float | None:
        """How far [s] behind the filter's time (its newest IMU stamp) a measurement may arrive
        with this strategy's innovations still exactly those of processing every measurement at
        its stamp, for measurements that arrive in stamp order; None where they depend on when
        measurements arrive.

        Such a log can then be scored on a replay with every measurement arriving at its
        stamp, which reruns nothing (``estwork tune``).
        """
        return None

    def on_imu(self, imu: ImuSample) -> list[Update]:
        """Predict to the sample; returns innovations of measurements applied on the way."""
        if imu.t_ns > self.filt.t_ns:
            self.filt.predict(imu)
        return []

    def on_measurement(self, z: Measurement) -> list[Update]:
        """Handle one arriving measurement."""
        raise NotImplementedError

    def estimate(self) -> Estimate:
        """The online estimate after the last event: the filter's, unless the strategy keeps its own
        (``horizon``'s output predictor)."""
        return self.filt.estimate()

    def online_arrays(self) -> tuple[int, FloatArray, FloatArray]:
        """The online estimate as ``(t_ns, x, P)``, the values of :meth:`estimate` without its copies.

        ``x`` and ``P`` may be the filter's own arrays (its ``estimate_arrays``): read them
        before the next event, never write them; where :attr:`online_arrays_fresh` is set,
        they stay valid after later events too (the filter never writes them again).
        """
        return self._online_default()

    def _estimate_arrays(self) -> tuple[int, FloatArray, FloatArray]:
        est = self.estimate()
        return est.t_ns, est.x, est.P

    def finalized(self) -> list[Estimate]:
        """Delay-compensated states that can no longer change, oldest first (since the last call)."""
        return []

    def on_end(self) -> list[Update]:
        """After the last event: fuse what the strategy still holds back (none by default)."""
        return []

    def finish(self) -> list[Estimate]:
        """All remaining delay-compensated states at the end of a replay."""
        return []

    def _apply(self, z: Measurement) -> Outcome:
        """Update through the gate with the filter and gate state as they are now; count the decision."""
        threshold, readmit = self.gate.threshold(self.filt.measurement_dim(z), z.t_ns)
        if readmit:
            widen_covariance(self.filt, z)
        innovation = self.filt.update(z, threshold)
        self.gate.record(innovation)
        if innovation.accepted:
            self.counts.applied += 1
        else:
            self.counts.gated += 1
        return Outcome(innovation, readmit)

    def _save(self) -> StrategyState:
        """Snapshot of the filter, the gate and the decision counts."""
        c = self.counts
        return StrategyState(self.filt.snapshot(), self.gate.snapshot(), c.applied, c.gated)

    def _load(self, state: StrategyState) -> None:
        """Rewind to a :meth:`_save`."""
        self.filt.restore(state.filt)
        self.gate.restore(state.gate)
        self.counts.applied, self.counts.gated = state.applied, state.gated


def widen_covariance(filt: Filter, z: Measurement) -> None:
    """Add the squared position innovation to the position variance (and per second to velocity).

    Used when the gate releases a locked-out filter: the filter keeps its state but
    trusts it no more than the measurement disagrees with it.  The innovation is of
    the sensor position, ``ν = z.p_ws − h(x)`` through the filter's own measurement
    model (the lever arm included).
    """
    filt.inflate_covariance(widening(filt, z.p_ws - filt.predict_position(z)))


def widening(filt: Filter, nu_p: FloatArray) -> FloatArray:
    """The covariance :func:`widen_covariance` adds for a position innovation ``nu_p`` [m], shape (3,).

    Returns:
        ``ΔP`` with ``ν²`` on the position and velocity variances, rows as ``cov_names``, shape (m, m).
    """
    m = len(filt.cov_names)
    dP = np.zeros((m, m))
    rows = np.arange(m)
    for block in (POSITION, VELOCITY):  # velocity: as if the offset built up over a second
        if block in filt.cov_blocks:
            i = rows[filt.cov_blocks[block]]
            dP[i, i] = nu_p**2
    return dP
