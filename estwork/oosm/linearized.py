"""What ``larsen`` and ``retrodict`` share: a history of linearised steps and one correction per measurement.

Both strategies apply a late measurement as **one correction of the current state**,
computed from the filter's linearisation (:class:`~estwork.filters.base.LinearizedFilter`):
the transition ``F`` and process noise ``Q`` of every IMU step since the stamp, and the
residual ``ν``, Jacobian ``H`` and noise ``R`` of the measurement at the filter's state at
its stamp.  Neither re-runs the steps since the stamp (``reprocess`` does).

The history keeps, for every IMU step, the filter's snapshot after it (refreshed after
corrections made at that time), the step's ``F`` and ``Q``, and the corrections applied
then, summed (``δx``, ``ΔP = P_before − P_after``).  The state at a stamp τ is the
snapshot of the last step at or before τ; a stamp between two IMU samples is reached by
one predict from it (the step split at τ, as ``reprocess`` splits it), and one more
predict to the next sample gives the transition of the rest of that step
(τ → t_{i+1}).  That is all the filter is run again: at most two sub-steps per
measurement, then the current state is restored.  The filter is asked for ``h``, ``H``
and ``R`` through its own ``linearize`` (its sensor model, lever arm and noise), never
here.

Every measurement goes through the gate with the innovation and ``S`` of its
correction; when the gate re-admits a locked-out filter, the position and velocity
variances are widened by the squared innovation at the stamp first (as
:func:`~estwork.oosm.base.widen_covariance` does).  Measurements newer than the filter
wait until the IMU passes their stamp; those older than ``horizon_s`` are counted too
late.  Unscented filters (``ukf``, ``ukf-eskf``) have no ``F``/``H``: the strategies
refuse them at start-up with a one-line error naming the filters that work.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass
from typing import TypeVar

import numpy as np

from estwork.errors import OosmError
from estwork.filters.base import (
    Estimate,
    Filter,
    ImuSample,
    Innovation,
    Linearization,
    LinearizedFilter,
    Measurement,
    Snapshot,
    Transition,
    nis_of,
)
from estwork.oosm.base import Strategy, StrategyOptions, Update, widening
from estwork.oosm.gate import Gate
from estwork.typing import FloatArray

__all__ = ["AtStamp", "Correction", "HistoryOptions", "LinearizedStrategy", "solve"]

_TRIM_BATCH = 64
"""History past the horizon is dropped in batches of at least this many steps (amortised)."""

LINEARIZED_FILTERS = "ekf, ekf-nobias, ekf-lever, eskf or a FilterpyAdapter"
"""The filters that provide ``F``, ``Q`` and ``H`` (named in the start-up error)."""


@dataclass(frozen=True, slots=True)
class HistoryOptions(StrategyOptions):
    """Options of the one-correction strategies.

    Attributes:
        horizon_s: History kept for late measurements [s]; older ones are counted as too late.
    """

    horizon_s: float = 2.0


OptionsT = TypeVar("OptionsT", bound=HistoryOptions)


@dataclass(slots=True)
class _Step:
    """One IMU step of the history: the state after it, its transition, the corrections made then."""

    t_ns: int
    imu: ImuSample | None
    snapshot: Snapshot
    transition: Transition | None
    dx: FloatArray | None = None
    dcov: FloatArray | None = None
    late_dx: FloatArray | None = None
    late_dcov: FloatArray | None = None
    factors: list[tuple[int, FloatArray]] | None = None

    def carry(self, dx: FloatArray, dcov: FloatArray) -> None:
        """Add a correction learned after the snapshot (applied to it when it is restored)."""
        self.late_dx = dx if self.late_dx is None else self.late_dx + dx
        self.late_dcov = dcov if self.late_dcov is None else self.late_dcov + dcov


@dataclass(frozen=True, slots=True)
class AtStamp:
    """The filter at a measurement's stamp τ and the linearised steps from τ to now.

    Attributes:
        lin: ``ν``, ``H``, ``R`` of the measurement at the state at τ.
        P: Covariance at τ (before this measurement), shape (m, m).
        transitions: ``F``, ``Q`` of every step from τ to now, oldest first (the first one is
            τ → t_{i+1} when τ falls inside an IMU step).
        corrections: Per transition, the ``(δx, ΔP)`` applied at its end (None: none).
        factors: The ``(I − K H)`` of measurements fused already whose stamps lie after τ:
            ``factors[0]`` before the first transition, ``factors[j + 1]`` at the end of
            transition ``j`` (Larsen's ``M*``), stamp order.
    """

    lin: Linearization
    P: FloatArray
    transitions: list[Transition]
    corrections: list[tuple[FloatArray, FloatArray] | None]
    factors: list[list[FloatArray]]


@dataclass(frozen=True, slots=True)
class Correction:
    """What a strategy makes of one late measurement.

    Attributes:
        nu: Innovation the gate and the records see, shape (k,).
        S: Its covariance, shape (k, k).
        dx: Correction of the current (error) state, shape (m,).
        dcov: Reduction ``ΔP`` of the current covariance, shape (m, m).
        carried: Per transition of :class:`AtStamp` but the last, the ``(δx, ΔP)`` of the stored
            state at its end, kept with that step's snapshot (empty: the history is left as it is).
        at_base: The same for the stored state at the stamp itself, when the stamp is an IMU
            stamp of the history (None: none).
        factor: ``I − K H`` of this measurement at its stamp, kept for later measurements
            stamped before it (None: none).
    """

    nu: FloatArray
    S: FloatArray
    dx: FloatArray
    dcov: FloatArray
    carried: tuple[tuple[FloatArray, FloatArray], ...] = ()
    at_base: tuple[FloatArray, FloatArray] | None = None
    factor: FloatArray | None = None


def solve(A: FloatArray, B: FloatArray) -> FloatArray:
    """``A⁻¹ B`` (least squares where ``A`` is singular to working precision)."""
    try:
        return np.asarray(np.linalg.solve(A, B), dtype=np.float64)
    except np.linalg.LinAlgError:
        return np.asarray(np.linalg.lstsq(A, B, rcond=None)[0], dtype=np.float64)


class LinearizedStrategy(Strategy[OptionsT]):
    """Base of ``larsen`` and ``retrodict``: history, state at the stamp, gate, correction.

    A subclass supplies :meth:`_correction`.

    Raises:
        OosmError: The filter has no linearisation (an unscented filter), or ``horizon_s <= 0``.
    """

    def __init__(self, filt: Filter, gate: Gate, options: OptionsT) -> None:
        super().__init__(filt, gate, options)
        if not isinstance(filt, LinearizedFilter):
            msg = (
                f"delay strategy {self.name!r} needs a filter with linearised steps (F, Q, H): "
                f"{LINEARIZED_FILTERS}; {filt.name!r} is not one (use reprocess or horizon with it)"
            )
            raise OosmError(msg)
        if not options.horizon_s > 0:
            msg = f"{self.name} horizon must be positive, got {options.horizon_s} s"
            raise OosmError(msg)
        self.lin_filt: LinearizedFilter = filt
        self.horizon_ns = round(options.horizon_s * 1e9)
        self._steps: list[_Step] = []
        self._times: list[int] = []
        self._pending: list[Measurement] = []

    # ------------------------------------------------------------------ history

    def _push(self, imu: ImuSample | None, transition: Transition | None) -> None:
        self._steps.append(_Step(self.filt.t_ns, imu, self.filt.snapshot(), transition))
        self._times.append(self.filt.t_ns)

    def _start(self) -> None:
        if not self._steps:
            self._push(None, None)

    def _trim(self) -> None:
        """Drop steps older than the horizon, keeping one at or before it as a base."""
        cut = bisect.bisect_right(self._times, self.filt.t_ns - self.horizon_ns) - 1
        if cut > _TRIM_BATCH:
            del self._steps[:cut]
            del self._times[:cut]

    def _at_stamp(self, i: int, z: Measurement) -> AtStamp:
        """The filter's linearisation at ``z.t_ns`` from step ``i`` (the last at or before it)."""
        steps, filt = self._steps, self.lin_filt
        base, last = steps[i], len(steps) - 1
        split = z.t_ns > base.t_ns
        if i == last and not split:  # stamped now
            return AtStamp(filt.linearize(z), filt.estimate().P, [], [], [[]])
        filt.restore(base.snapshot)
        if base.late_dx is not None and base.late_dcov is not None:
            filt.correct(base.late_dx, base.late_dcov)
        transitions: list[Transition] = []
        corrections: list[tuple[FloatArray, FloatArray] | None] = []
        start = i + 1
        if split:
            nxt = steps[i + 1]  # exists: base.t_ns < z.t_ns <= now
            if nxt.imu is None:  # only the first step has no sample
                msg = f"{self.name}: history step at t_ns {nxt.t_ns} has no IMU sample"
                raise OosmError(msg)
            filt.predict(nxt.imu.at(z.t_ns))  # split the step at the stamp
            lin, P = filt.linearize(z), filt.estimate().P
            filt.predict(nxt.imu)  # the rest of the step: τ → t_{i+1}
            transitions.append(filt.transition())
            corrections.append(None if nxt.dx is None or nxt.dcov is None else (nxt.dx, nxt.dcov))
            start = i + 2
        else:
            lin, P = filt.linearize(z), filt.estimate().P
        for s in steps[start:]:
            if s.transition is not None:
                transitions.append(s.transition)
                corrections.append(None if s.dx is None or s.dcov is None else (s.dx, s.dcov))
        filt.restore(steps[-1].snapshot)  # back to now
        factors = [[f for t_ns, f in base.factors or () if t_ns > z.t_ns]]
        factors.extend([f for _, f in s.factors or ()] for s in steps[i + 1 :])
        return AtStamp(lin, P, transitions, corrections, factors)

    # ------------------------------------------------------------------ events

    def on_imu(self, imu: ImuSample) -> list[Update]:
        """Predict and record the step; then fuse waiting measurements the IMU has now passed."""
        self._start()
        out: list[Update] = []
        if imu.t_ns > self.filt.t_ns:
            self.filt.predict(imu)
            self._push(imu, self.lin_filt.transition())
        if self._pending:
            self._pending.sort(key=lambda z: (z.t_ns, z.t_recv_ns))
            while self._pending and self._pending[0].t_ns <= self.filt.t_ns:
                out.extend(self._fuse(self._pending.pop(0)))
        self._trim()
        return out

    def on_measurement(self, z: Measurement) -> list[Update]:
        """Wait (stamp after now), count as too late (past the horizon), or correct now."""
        self._start()
        if z.t_ns > self.filt.t_ns:
            self._pending.append(z)
            return []
        if self.filt.t_ns - z.t_ns > self.horizon_ns:
            self.counts.too_late += 1
            return []
        return self._fuse(z)

    def finish(self) -> list[Estimate]:
        """End of a replay: measurements the IMU never reached stay undecided (``updates_after_end``)."""
        self._pending = []
        return []

    def _fuse(self, z: Measurement) -> list[Update]:
        """Gate and apply one measurement as one correction of the current state."""
        i = bisect.bisect_right(self._times, z.t_ns) - 1
        if i < 0:
            self.counts.too_late += 1
            return []
        at = self._at_stamp(i, z)
        threshold, readmit = self.gate.threshold(len(at.lin.nu), z.t_ns)
        widen = None
        if readmit:  # the gate releases a locked-out filter: trust the state less first
            widen = widening(self.filt, at.lin.nu[:3])
            self.filt.inflate_covariance(widen)
        c = self._correction(at, widen)
        nis = nis_of(c.nu, c.S)
        accepted = not (threshold is not None and nis > threshold)
        innovation = Innovation(z.t_ns, c.nu, c.S, nis, accepted)
        self.gate.record(innovation)
        step = self._steps[-1]
        if accepted:
            P_before = self.filt.estimate().P
            self.lin_filt.correct(c.dx, c.dcov)
            dP = P_before - self.filt.estimate().P
            step.dx = c.dx.copy() if step.dx is None else step.dx + c.dx
            step.dcov = dP if step.dcov is None else step.dcov + dP
            self.counts.applied += 1
            for later, (dx_j, dcov_j) in zip(self._steps[i + 1 : -1], c.carried, strict=False):
                later.carry(dx_j, dcov_j)  # the last step is now: the filter itself was corrected
            base = self._steps[i]
            if c.at_base is not None and base is not step and base.t_ns == z.t_ns:
                base.carry(*c.at_base)
            if c.factor is not None:
                base.factors = [*(base.factors or ()), (z.t_ns, c.factor)]
                base.factors.sort(key=lambda e: e[0])
        else:
            self.counts.gated += 1
        if accepted or readmit:
            step.snapshot = self.filt.snapshot()
        return [(z, innovation)]

    def _correction(self, at: AtStamp, widen: FloatArray | None) -> Correction:
        """The correction of the current state for the measurement linearised in ``at``.

        Args:
            at: The filter at the stamp and the steps since.
            widen: Covariance added to the current state by a gate re-admission (None: none).
        """
        raise NotImplementedError
