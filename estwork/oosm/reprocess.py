"""``reprocess``: exact reprocessing of late measurements from a bounded snapshot history (MSF style).

A late measurement restores the state (filter, gate and decision counts) of the
last IMU step before its stamp, is applied at its exact stamp (the IMU step that
spans it is split), and every later input is run again.  Every rerun update goes
through the gate again with the state it then has, so decisions, re-admissions and
counts come out as processing everything in stamp order gives them: the
delay-compensated states equal stamp-order processing, gate on or off.  Measurements
newer than the filter wait until the IMU passes their stamp; measurements older than
the history horizon are counted and not applied.
"""

from __future__ import annotations

import bisect
from collections.abc import Callable
from dataclasses import dataclass

from estwork.errors import OosmError
from estwork.filters.base import Estimate, Filter, ImuSample, Measurement, Snapshot
from estwork.oosm.base import Outcome, Strategy, StrategyOptions, StrategyState, Update
from estwork.oosm.gate import Gate
from estwork.oosm.registry import register_strategy

__all__ = ["Reprocess", "ReprocessOptions"]

_TRIM_BATCH = 64
"""Entries past the horizon are dropped in batches of at least this many (amortised)."""


@dataclass(frozen=True, slots=True)
class ReprocessOptions(StrategyOptions):
    """Options of ``reprocess``.

    Attributes:
        horizon_s: History kept for late measurements [s]; older ones are counted as too late.
    """

    horizon_s: float = 2.0


@dataclass(slots=True)
class _Entry:
    """One step of the history, in stamp order.

    An IMU entry (``z`` None) holds the restorable state after its step; a measurement
    entry holds the measurement and its latest decision.
    """

    t_ns: int
    imu: ImuSample | None = None
    z: Measurement | None = None
    state: StrategyState | None = None
    estimate: Estimate | None = None
    accepted: bool | None = None
    readmitted: bool = False


def _stamp(entry: _Entry) -> int:
    return entry.t_ns


@register_strategy("reprocess", options=ReprocessOptions)
class Reprocess(Strategy[ReprocessOptions]):
    """Exact reprocessing from a bounded snapshot history."""

    produces_compensated = True

    def __init__(self, filt: Filter, gate: Gate, options: ReprocessOptions) -> None:
        super().__init__(filt, gate, options)
        # a filter that reads its estimate off a snapshot saves the copies of an estimate per step
        self._estimate_from: Callable[[Snapshot], Estimate] | None = getattr(filt, "estimate_from", None)
        self._steps_since_trim = 0
        if not options.horizon_s > 0:
            msg = f"reprocess horizon must be positive, got {options.horizon_s} s"
            raise OosmError(msg)
        self.horizon_ns = round(options.horizon_s * 1e9)
        self._entries: list[_Entry] = []
        self._pending: list[Measurement] = []
        self._final: list[Estimate] = []

    @classmethod
    def stamp_order_within_s(cls, options: ReprocessOptions) -> float | None:
        """Up to the horizon a late measurement is applied at its stamp, with every earlier
        stamp already in (they arrived before it), and everything after it rerun: its innovation
        is that of stamp order (a measurement that overtakes an earlier-stamped one is recorded
        with the innovation of its first application, before the rerun)."""
        return options.horizon_s

    # ------------------------------------------------------------------ history entries (one way each)

    def _state_entry(self, imu: ImuSample | None) -> _Entry:
        """The entry of an IMU step (None: the start), holding the state after it."""
        entry = _Entry(self.filt.t_ns, imu=imu)
        self._refresh(entry)
        return entry

    def _refresh(self, entry: _Entry) -> None:
        """Store the state after a (rerun) step in its entry (the estimate read off it later, where
        the filter can)."""
        entry.state = self._save()
        if self._estimate_from is None:
            entry.estimate = self.filt.estimate()

    def _entry_estimate(self, entry: _Entry) -> Estimate | None:
        """The delay-compensated state of an IMU entry (None for a measurement entry)."""
        read = self._estimate_from
        if read is None or entry.estimate is not None or entry.state is None or entry.z is not None:
            return entry.estimate
        return read(entry.state.filt)

    def _measurement_entry(self, z: Measurement, outcome: Outcome) -> _Entry:
        """The entry of an applied measurement, with its decision."""
        return _Entry(z.t_ns, z=z, accepted=outcome.innovation.accepted, readmitted=outcome.readmitted)

    def _start(self) -> None:
        if not self._entries:
            self._entries.append(self._state_entry(None))

    def _trim(self) -> None:
        """Drop history older than the horizon, keeping one restorable entry before it.

        Called every ``_TRIM_BATCH`` steps (the history kept is never less than needed:
        a measurement within the horizon finds its restorable entry either way).
        """
        self._steps_since_trim = 0
        limit = self.filt.t_ns - self.horizon_ns
        cut = 0
        for i, e in enumerate(self._entries):
            if e.t_ns > limit:
                break
            if e.z is None:
                cut = i
        if cut > _TRIM_BATCH:
            self._final.extend(self._estimates(self._entries[:cut]))
            del self._entries[:cut]

    def _estimates(self, entries: list[_Entry]) -> list[Estimate]:
        read = self._estimate_from
        if read is None:
            return [e.estimate for e in entries if e.estimate is not None]
        # as _entry_estimate per entry: an IMU entry's state read off its snapshot
        return [read(e.state.filt) for e in entries if e.z is None and e.state is not None]

    def finalized(self) -> list[Estimate]:
        """States whose window for late measurements has closed, since the last call."""
        out, self._final = self._final, []
        return out

    def finish(self) -> list[Estimate]:
        """Every state still in the history (the end of a replay)."""
        out = self.finalized()
        out.extend(self._estimates(self._entries))
        self._entries = []
        return out

    # ------------------------------------------------------------------ events

    def on_imu(self, imu: ImuSample) -> list[Update]:
        """Apply waiting measurements stamped up to ``imu.t_ns`` at their stamps, then predict."""
        if not self._entries:
            self._start()
        out: list[Update] = []
        pending = self._pending
        if pending:
            if len(pending) > 1:
                pending.sort(key=lambda z: (z.t_ns, z.t_recv_ns))
            while pending and pending[0].t_ns <= imu.t_ns:
                z = pending.pop(0)
                if z.t_ns > self.filt.t_ns:
                    self.filt.predict(imu.at(z.t_ns))  # split the step at the stamp
                outcome = self._apply(z)
                self._entries.append(self._measurement_entry(z, outcome))
                out.append((z, outcome.innovation))
        filt = self.filt
        if imu.t_ns > filt.t_ns:
            filt.predict(imu)
        entry = _Entry(filt.t_ns, imu=imu)
        self._refresh(entry)
        self._entries.append(entry)
        self._steps_since_trim += 1
        if self._steps_since_trim >= _TRIM_BATCH:
            self._trim()
        return out

    def on_measurement(self, z: Measurement) -> list[Update]:
        """Defer, apply now, or rewind, apply at the stamp and rerun."""
        self._start()
        if z.t_ns > self.filt.t_ns:
            self._pending.append(z)  # newer than the filter: applied when the IMU passes it
            return []
        if z.t_ns == self.filt.t_ns:
            outcome = self._apply(z)
            self._entries.append(self._measurement_entry(z, outcome))
            return [(z, outcome.innovation)]
        if self.filt.t_ns - z.t_ns > self.horizon_ns:
            self.counts.too_late += 1  # older than the horizon: reported, never applied
            return []
        j = bisect.bisect_right(self._entries, z.t_ns, key=_stamp)  # after everything stamped <= t_m
        i = next((k for k in range(j - 1, -1, -1) if self._entries[k].z is None), None)
        state = None if i is None else self._entries[i].state
        if i is None or state is None:
            self.counts.too_late += 1
            return []
        self._load(state)
        self._rerun(i + 1, j)
        nxt = self._next_imu(j)
        if z.t_ns > self.filt.t_ns and nxt is not None:
            self.filt.predict(nxt.at(z.t_ns))
        outcome = self._apply(z)
        self._entries.insert(j, self._measurement_entry(z, outcome))
        self._rerun(j + 1, len(self._entries))
        return [(z, outcome.innovation)]

    def _next_imu(self, start: int) -> ImuSample | None:
        for e in self._entries[start:]:
            if e.imu is not None:
                return e.imu
        return None

    def _rerun(self, start: int, stop: int) -> None:
        """Run entries[start:stop] again from the restored state, deciding every update anew."""
        for k in range(start, stop):
            e = self._entries[k]
            if e.z is None:
                if e.imu is not None and e.imu.t_ns > self.filt.t_ns:
                    self.filt.predict(e.imu)
                    self.counts.reprocessed_steps += 1
                self._refresh(e)
            else:
                nxt = self._next_imu(k + 1)
                if e.z.t_ns > self.filt.t_ns and nxt is not None:
                    self.filt.predict(nxt.at(e.z.t_ns))
                outcome = self._apply(e.z)  # the gate decides again, as stamp order would
                e.accepted, e.readmitted = outcome.innovation.accepted, outcome.readmitted
