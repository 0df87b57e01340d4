"""Delayed-measurement strategies.

- ``naive``: apply each measurement on arrival as if it were current.
- ``drop``: discard measurements older than ``tolerance_s``, apply the rest on arrival.
- ``reprocess``: keep a bounded history of filter snapshots and inputs; a late
  measurement restores the state before its stamp, is applied at its exact stamp
  (the IMU step that spans it is split), and every later input is run again.
  The result equals processing everything in stamp order.  Measurements newer
  than the filter wait until the IMU passes their stamp; measurements older than
  the history horizon are counted and not applied.
"""

from __future__ import annotations

import bisect
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from estwork.errors import OosmError
from estwork.filters.base import Estimate, Filter, ImuSample, Innovation, Measurement
from estwork.oosm.gate import Gate

__all__ = ["STRATEGIES", "Drop", "Naive", "Reprocess", "Strategy", "make_strategy"]


@dataclass
class Counts:
    """What happened to the measurements."""

    applied: int = 0
    gated: int = 0
    dropped: int = 0
    too_late: int = 0
    reprocessed_steps: int = 0


class Strategy:
    """Base: feeds IMU samples and measurements to a filter.

    Both ``on_imu`` and ``on_measurement`` return the ``(measurement, innovation)``
    pairs of the updates they made (empty when a measurement was dropped, deferred
    or too late).
    """

    name = ""

    def __init__(self, filt: Filter, gate: Gate) -> None:
        self.filt = filt
        self.gate = gate
        self.counts = Counts()
        self._last_reset = False

    def on_imu(self, imu: ImuSample) -> list[tuple[Measurement, Innovation]]:
        """Predict to the sample; returns innovations of measurements applied on the way."""
        if imu.t_ns > self.filt.t_ns:
            self.filt.predict(imu)
        return []

    def on_measurement(self, z: Measurement) -> list[tuple[Measurement, Innovation]]:
        """Handle one arriving measurement."""
        raise NotImplementedError

    def finalized(self) -> list[Estimate]:
        """Delay-compensated states that can no longer change (reprocess only), oldest first."""
        return []

    def finish(self) -> list[Estimate]:
        """All remaining delay-compensated states at the end of a replay."""
        return []

    def _apply(
        self, z: Measurement, *, decided: bool | None = None, reset: bool = False
    ) -> Innovation | None:
        """Update with the gate (or with an earlier decision when re-running)."""
        if decided is False:
            return None
        threshold = None
        if decided is None:
            threshold, reset = self.gate.threshold(self.filt.measurement_dim(z), z.t_ns)
        if reset:
            widen_covariance(self.filt, z)
        self._last_reset = reset
        innovation = self.filt.update(z, threshold)
        if decided is None:
            self.gate.record(innovation)
            if innovation.accepted:
                self.counts.applied += 1
            else:
                self.counts.gated += 1
        return innovation


def widen_covariance(filt: Filter, z: Measurement) -> None:
    """Add the squared position innovation to the position variance (and per second to velocity).

    Used when the gate releases a locked-out filter: the filter keeps its state but
    trusts it no more than the measurement disagrees with it.
    """
    est = filt.estimate()
    P = est.P.copy()
    nu = z.p_ws - est.x[0:3]
    for axis, name in enumerate(("px", "py", "pz")):
        if name in filt.cov_names:
            i = filt.cov_names.index(name)
            P[i, i] += nu[axis] ** 2
    for axis, name in enumerate(("vx", "vy", "vz")):
        if name in filt.cov_names:
            i = filt.cov_names.index(name)
            P[i, i] += nu[axis] ** 2  # as if the offset built up over a second
    filt.initialize(est.x, P, est.t_ns)


class Naive(Strategy):
    """Apply on arrival, ignoring the stamp."""

    name = "naive"

    def on_measurement(self, z: Measurement) -> list[tuple[Measurement, Innovation]]:
        innovation = self._apply(z)
        return [(z, innovation)] if innovation is not None else []


class Drop(Strategy):
    """Discard measurements older than ``tolerance_s``; apply the rest on arrival."""

    name = "drop"

    def __init__(self, filt: Filter, gate: Gate, *, tolerance_s: float = 0.02) -> None:
        super().__init__(filt, gate)
        self.tolerance_ns = round(tolerance_s * 1e9)

    def on_measurement(self, z: Measurement) -> list[tuple[Measurement, Innovation]]:
        if self.filt.t_ns - z.t_ns > self.tolerance_ns:
            self.counts.dropped += 1
            return []
        innovation = self._apply(z)
        return [(z, innovation)] if innovation is not None else []


@dataclass(order=True)
class _Entry:
    t_ns: int
    order: int
    kind: str = field(compare=False)  # "state" (restorable), "imu", "meas"
    imu: ImuSample | None = field(default=None, compare=False)
    z: Measurement | None = field(default=None, compare=False)
    snapshot: Any = field(default=None, compare=False)
    accepted: bool | None = field(default=None, compare=False)
    estimate: Estimate | None = field(default=None, compare=False)
    reset: bool = field(default=False, compare=False)


class Reprocess(Strategy):
    """Exact reprocessing from a bounded snapshot history (MSF style)."""

    name = "reprocess"

    def __init__(self, filt: Filter, gate: Gate, *, horizon_s: float = 2.0) -> None:
        super().__init__(filt, gate)
        if not horizon_s > 0:
            msg = f"reprocess horizon must be positive, got {horizon_s} s"
            raise OosmError(msg)
        self.horizon_ns = round(horizon_s * 1e9)
        self._entries: list[_Entry] = []
        self._pending: list[Measurement] = []
        self._final: list[Estimate] = []
        self._seq = 0

    def _push(self, entry: _Entry) -> None:
        self._seq += 1
        entry.order = self._seq
        self._entries.append(entry)

    def _start(self) -> None:
        if not self._entries:
            self._push(
                _Entry(self.filt.t_ns, 0, "imu", snapshot=self.filt.snapshot(), estimate=self.filt.estimate())
            )

    def _trim(self) -> None:
        """Drop history older than the horizon, keeping one restorable entry before it."""
        limit = self.filt.t_ns - self.horizon_ns
        cut = 0
        for i, e in enumerate(self._entries):
            if e.t_ns > limit:
                break
            if e.kind == "imu":
                cut = i
        if cut > 64:
            self._final.extend(
                e.estimate for e in self._entries[:cut] if e.kind == "imu" and e.estimate is not None
            )
            del self._entries[:cut]

    def finalized(self) -> list[Estimate]:
        """States whose window for late measurements has closed, since the last call."""
        out, self._final = self._final, []
        return out

    def finish(self) -> list[Estimate]:
        """Every state still in the history (the end of a replay)."""
        out = self.finalized()
        out.extend(e.estimate for e in self._entries if e.kind == "imu" and e.estimate is not None)
        self._entries = []
        return out

    def on_imu(self, imu: ImuSample) -> list[tuple[Measurement, Innovation]]:
        self._start()
        out = []
        self._pending.sort(key=lambda z: (z.t_ns, z.t_recv_ns))
        while self._pending and self._pending[0].t_ns <= imu.t_ns:
            z = self._pending.pop(0)
            if z.t_ns > self.filt.t_ns:
                self.filt.predict(imu.at(z.t_ns))  # split the step at the stamp
            innovation = self._apply(z)
            self._push(
                _Entry(z.t_ns, 0, "meas", z=z, accepted=None if innovation is None else innovation.accepted)
            )
            if innovation is not None:
                out.append((z, innovation))
        if imu.t_ns > self.filt.t_ns:
            self.filt.predict(imu)
        self._push(
            _Entry(imu.t_ns, 0, "imu", imu=imu, snapshot=self.filt.snapshot(), estimate=self.filt.estimate())
        )
        self._trim()
        return out

    def on_measurement(self, z: Measurement) -> list[tuple[Measurement, Innovation]]:
        self._start()
        if z.t_ns > self.filt.t_ns:
            self._pending.append(z)  # newer than the filter: applied when the IMU passes it
            return []
        if z.t_ns == self.filt.t_ns:
            innovation = self._apply(z)
            self._push(
                _Entry(z.t_ns, 0, "meas", z=z, accepted=None if innovation is None else innovation.accepted)
            )
            return [(z, innovation)] if innovation is not None else []
        if self.filt.t_ns - z.t_ns > self.horizon_ns:
            self.counts.too_late += 1  # older than the horizon: reported, never applied
            return []
        times = [e.t_ns for e in self._entries]
        j = bisect.bisect_right(times, z.t_ns)  # insert after everything stamped <= t_m
        i = next((k for k in range(j - 1, -1, -1) if self._entries[k].kind == "imu"), None)
        if i is None or self._entries[i].snapshot is None:
            self.counts.too_late += 1
            return []
        self.filt.restore(self._entries[i].snapshot)
        self._rerun(i + 1, j)
        nxt = self._next_imu(j)
        if z.t_ns > self.filt.t_ns and nxt is not None:
            self.filt.predict(nxt.at(z.t_ns))
        innovation = self._apply(z)
        entry = self._meas_entry(z, innovation)
        self._seq += 1
        entry.order = self._seq
        self._entries.insert(j, entry)
        self._rerun(j + 1, len(self._entries))
        return [(z, innovation)] if innovation is not None else []

    def _meas_entry(self, z: Measurement, innovation: Innovation | None) -> _Entry:
        accepted = None if innovation is None else innovation.accepted
        return _Entry(z.t_ns, 0, "meas", z=z, accepted=accepted, reset=self._last_reset)

    def _next_imu(self, start: int) -> ImuSample | None:
        for e in self._entries[start:]:
            if e.kind == "imu" and e.imu is not None:
                return e.imu
        return None

    def _rerun(self, start: int, stop: int) -> None:
        """Run entries[start:stop] again from the restored state, refreshing snapshots."""
        for k in range(start, stop):
            e = self._entries[k]
            if e.kind == "imu":
                assert e.imu is not None
                if e.imu.t_ns > self.filt.t_ns:
                    self.filt.predict(e.imu)
                    self.counts.reprocessed_steps += 1
                e.snapshot = self.filt.snapshot()
                e.estimate = self.filt.estimate()
            else:
                assert e.z is not None
                nxt = self._next_imu(k + 1)
                if e.z.t_ns > self.filt.t_ns and nxt is not None:
                    self.filt.predict(nxt.at(e.z.t_ns))
                self._apply(e.z, decided=e.accepted, reset=e.reset)


STRATEGIES: dict[str, Callable[..., Strategy]] = {"naive": Naive, "drop": Drop, "reprocess": Reprocess}


def make_strategy(name: str, filt: Filter, gate: Gate, **options: float) -> Strategy:
    """Build the strategy ``name``; an unknown name lists the valid ones."""
    if name not in STRATEGIES:
        msg = f"Unknown delay strategy {name!r}; choose one of {sorted(STRATEGIES)}."
        raise OosmError(msg)
    return STRATEGIES[name](filt, gate, **options)
