"""``horizon``: PX4 EKF2 style — the filter runs on a delayed horizon, an output predictor brings it to now.

The filter is fed the IMU samples ``delay`` behind the newest one, so every
measurement whose lag is at most ``delay`` has arrived before the filter reaches
its stamp and is fused in stamp order (the IMU step that spans the stamp is split,
as ``reprocess`` does): the delayed filter is exactly the stamp-ordered filter, and
its states are the delay-compensated output.  ``delay`` starts at ``delay_s`` and
grows to the largest lag seen (at most ``horizon_s``; older measurements are counted
too late).  A measurement that arrives later than the current delay (the first one,
when ``delay_s`` is 0; a new largest lag under jitter) rewinds the filter once to the
state it kept before the sample that spans the stamp, puts the samples and
measurements since back into the queue and grows the delay: the delayed filter stays
the stamp-ordered filter.  Its states are handed out once no rewind can reach them
(older than the oldest kept state, about ``horizon_s``).

The online estimate is the output predictor's (:mod:`estwork.oosm.output_predictor`):
the delayed filter's state carried to the newest IMU sample with the filter's own
model, and pulled toward the delayed filter, each time that steps, by PX4's
complementary correction (``Ekf::calcOutputStates``) with the gains
``g = dt / clamp(τ, dt, 10 s)`` of the time constants ``tau_pos_s`` and ``tau_vel_s``
(the attitude with the velocity's: its error shows in the velocity; PX4 corrects it
over twice the delay).  At the defaults (``τ`` below one IMU step: every gain 1) the
online state is the delayed filter's propagated through the buffered samples, as
``reprocess`` has it online; PX4's 0.25 s gives a smoother but lagging output.  At
full gain the predictor is corrected only after a step that updated the filter: a
step that only predicted moves the filter along the path the predictor already
integrated (up to a bias change since that sample was integrated, which the next
update's correction takes up).  The
online covariance is the delayed filter's carried through the model's ``F`` and
``Q`` over the window.  When the delay is zero the filter is at the present and the
online estimate is the filter's.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from estwork.errors import OosmError
from estwork.filters.base import Estimate, Filter, ImuSample, Measurement, Snapshot
from estwork.filters.layout import ATTITUDE, POSITION, VELOCITY
from estwork.oosm.base import Strategy, StrategyOptions, StrategyState, Update
from estwork.oosm.gate import Gate
from estwork.oosm.output_predictor import OutputPredictor
from estwork.oosm.registry import register_strategy
from estwork.typing import FloatArray

__all__ = ["Horizon", "HorizonOptions"]


@dataclass(frozen=True, slots=True)
class HorizonOptions(StrategyOptions):
    """Options of ``horizon``.

    Attributes:
        horizon_s: Largest delay the filter may run behind [s]; older measurements are too late.
        delay_s: Delay the filter starts at [s] (it grows to the largest lag seen).
        tau_vel_s: Time constant of the output predictor's velocity correction [s] (PX4
            EKF2_TAU_VEL, 0.25 s there); at most one IMU step: corrected fully each step.
        tau_pos_s: Time constant of its position correction [s] (PX4 EKF2_TAU_POS, 0.25 s).
    """

    horizon_s: float = 0.5
    delay_s: float = 0.0
    tau_vel_s: float = 1e-3
    tau_pos_s: float = 1e-3


def _gain(dt_s: float, tau_s: float) -> float:
    """PX4's per-step gain ``dt / clamp(τ, dt, 10 s)`` (1 when ``τ ≤ dt``)."""
    return dt_s / min(max(tau_s, dt_s), 10.0) if dt_s > 0 else 1.0


@dataclass(slots=True)
class _Step:
    """One IMU step of the delayed filter, kept for a rewind within the horizon.

    Attributes:
        before: Filter, gate and counts before the step.
        imu: The sample it consumed.
        fused: The measurements fused during the step.
        after: The delay-compensated state at the sample's stamp; None: the state the next
            step starts from (no measurement of that stamp was fused after it).
    """

    before: StrategyState
    imu: ImuSample
    fused: list[Measurement]
    after: Estimate | None


@register_strategy("horizon", options=HorizonOptions)
class Horizon(Strategy[HorizonOptions]):
    """Delayed-horizon filter with a PX4-style output predictor."""

    produces_compensated = True
    compiled_parts = "covariance window"

    def __init__(self, filt: Filter, gate: Gate, options: HorizonOptions) -> None:
        super().__init__(filt, gate, options)
        if not options.horizon_s > 0 or not 0 <= options.delay_s <= options.horizon_s:
            msg = f"horizon needs 0 <= delay_s <= horizon_s and horizon_s > 0, got {options}"
            raise OosmError(msg)
        if not (options.tau_vel_s > 0 and options.tau_pos_s > 0):
            msg = f"horizon time constants must be positive, got {options}"
            raise OosmError(msg)
        self.horizon_ns = round(options.horizon_s * 1e9)
        self.delay_ns = round(options.delay_s * 1e9)
        self._imu: deque[ImuSample] = deque()
        self._pending: list[Measurement] = []
        self._steps: deque[_Step] = deque()
        self._final: list[Estimate] = []
        self._started = False  # the initial state handed out as the first compensated one
        self._reported: set[int] = set()  # ids of re-queued measurements whose innovation was handed out
        self._now_ns = filt.t_ns
        self._out = OutputPredictor(filt)
        self._moved = False  # the filter was updated outside a step since the predictor's last correction
        self._x = np.zeros(len(filt.state_names))  # the online state handed out by online_arrays
        rows, b = np.arange(len(filt.state_names)), filt.blocks
        self._pv = np.concatenate([rows[b[POSITION]], rows[b[VELOCITY]]])  # where the predictor writes
        self._pvq = np.concatenate([self._pv, rows[b[ATTITUDE]]]) if ATTITUDE in b else self._pv
        self._view: Callable[[], tuple[int, FloatArray, FloatArray]] | None = getattr(
            filt, "estimate_arrays", None
        )
        # a filter that reads its estimate off a snapshot saves the copies of an estimate per step
        self._estimate_from: Callable[[Snapshot], Estimate] | None = getattr(filt, "estimate_from", None)

    # ------------------------------------------------------------------ delayed filter

    def _advance(self, *, track: bool = True) -> list[Update]:
        """Run the filter over the buffered samples up to ``now − delay``, fusing in stamp order.

        Args:
            track: Correct the output predictor after each step (False: it is reset afterwards).
        """
        out: list[Update] = []
        limit = self._now_ns - self.delay_ns
        o, filt, buffered, steps, pending, predictor = (
            self.options,
            self.filt,
            self._imu,
            self._steps,
            self._pending,
            self._out,
        )
        while buffered and buffered[0].t_ns <= limit:
            imu = buffered.popleft()
            before = self._save()
            fused: list[Measurement] = []
            t_before = filt.t_ns
            if len(pending) > 1:
                pending.sort(key=lambda z: (z.t_ns, z.t_recv_ns))
            while pending and pending[0].t_ns < imu.t_ns:
                z = pending.pop(0)
                if z.t_ns > filt.t_ns:
                    filt.predict(imu.at(z.t_ns))  # split the step at the stamp
                out.append(self._fuse(z, fused))
            if imu.t_ns > filt.t_ns:
                filt.predict(imu)
            # the state at an IMU stamp is the one before measurements of that stamp (as in reprocess);
            # read off the next step's starting snapshot where none is fused here and the filter can
            after = None
            if self._estimate_from is None or (pending and pending[0].t_ns == imu.t_ns):
                after = filt.estimate()
            while pending and pending[0].t_ns == imu.t_ns:
                out.append(self._fuse(pending.pop(0), fused))
            steps.append(_Step(before, imu, fused, after))
            if not track:
                continue
            dt_s = (imu.t_ns - t_before) * 1e-9
            gain_p, gain_v = _gain(dt_s, o.tau_pos_s), _gain(dt_s, o.tau_vel_s)
            updated = bool(fused) or self._moved
            self._moved = False
            predictor.advance(updated=updated)
            if updated or gain_p < 1.0 or gain_v < 1.0:  # at full gain a bare step needs no correction
                predictor.correct(gain_p, gain_v, gain_v)
        self._trim()
        if not self._reported:
            return out
        handed = [u for u in out if id(u[0]) not in self._reported]  # a re-run is not handed out again
        self._reported.difference_update(id(u[0]) for u in out)
        return handed

    def _fuse(self, z: Measurement, fused: list[Measurement]) -> Update:
        fused.append(z)
        return z, self._apply(z).innovation

    def _trim(self) -> None:
        """Hand out the steps no rewind can reach (the one before the horizon boundary stays)."""
        boundary = self._now_ns - self.horizon_ns
        steps = self._steps
        while len(steps) > 1 and (steps[1].before.filt.t_ns or 0) <= boundary:
            self._final.append(self._after(steps.popleft(), steps[0]))

    def _after(self, step: _Step, following: _Step | None) -> Estimate:
        """The delay-compensated state of ``step``, whose next step (None: none yet) is ``following``."""
        if step.after is not None:
            return step.after
        if following is None or self._estimate_from is None:
            return self.filt.estimate()  # the last step: the filter is where it ended
        return self._estimate_from(following.before.filt)

    def _rewind(self, z: Measurement) -> bool:
        """Go back to the kept state before the step that spans ``z``'s stamp; False when none is kept."""
        k = len(self._steps) - 1
        while k >= 0 and (self._steps[k].before.filt.t_ns or 0) > z.t_ns:
            k -= 1
        if k < 0:
            return False
        redo = [self._steps[j] for j in range(k, len(self._steps))]
        for _ in redo:
            self._steps.pop()
        self._load(redo[0].before)
        self._imu.extendleft(reversed([step.imu for step in redo]))
        again = [m for step in redo for m in step.fused]
        self._reported.update(id(m) for m in again)
        self._pending.extend(again)
        return True

    def _start(self) -> None:
        """Before the first event: the initial state is the first compensated one (as ``reprocess``'s)."""
        if not self._started:
            self._started = True
            self._final.append(self.filt.estimate())

    def on_imu(self, imu: ImuSample) -> list[Update]:
        """Step the output predictor to the sample, then the delayed filter up to its horizon."""
        self._start()
        self._now_ns = imu.t_ns
        self._imu.append(imu)
        self._out.step(imu)
        out = self._advance()
        if not self._imu:  # the filter is at the present: nothing to predict
            self._out.reset()
        return out

    def on_measurement(self, z: Measurement) -> list[Update]:
        """Wait for the horizon to pass the stamp; one later than the delay rewinds and grows it."""
        self._start()
        lag_ns = self._now_ns - z.t_ns
        if lag_ns > self.horizon_ns:
            self.counts.too_late += 1
            return []
        self.delay_ns = max(self.delay_ns, lag_ns)
        if z.t_ns >= self.filt.t_ns:
            self._pending.append(z)
            return []
        if not self._rewind(z):
            self._moved = True  # the filter changed between two steps: corrected at the next one
            if self._steps and self._steps[-1].after is None:
                self._steps[-1].after = self.filt.estimate()  # the state the last step ended in
            return [(z, self._apply(z).innovation)]  # nothing kept that far back: fused now, once
        self._pending.append(z)
        out = self._advance(track=False)
        self._out.reset()  # carry the rewound filter to now again, once
        for sample in self._imu:
            self._out.step(sample)
        return out

    def estimate(self) -> Estimate:
        """The output predictor's state and covariance at now (the filter's other states)."""
        if not self._imu:
            return self.filt.estimate()
        t_ns, x, P = self._estimate_arrays()
        return Estimate(t_ns, x.copy(), P.copy())

    def _estimate_arrays(self) -> tuple[int, FloatArray, FloatArray]:
        """``(t_ns, x, P)`` of :meth:`estimate`; ``x`` is this strategy's buffer, rewritten every call."""
        if self._view is None:
            est = self.filt.estimate()
            t_ns, x_d, P_d = est.t_ns, est.x, est.P
        else:
            t_ns, x_d, P_d = self._view()
        if not self._imu:
            return t_ns, x_d, P_d
        x = self._x
        x[:] = x_d
        p, v, q = self._out.state()
        if q is None:
            x[self._pv] = (*p, *v)
        else:
            x[self._pvq] = (*p, *v, *q) if q[3] >= 0 else (*p, *v, -q[0], -q[1], -q[2], -q[3])
        return self._out.t_ns, x, self._out.covariance(P_d)

    def finalized(self) -> list[Estimate]:
        """The delayed filter's states that no rewind can change any more, since the last call."""
        out, self._final = self._final, []
        return out

    def on_end(self) -> list[Update]:
        """The delayed filter run up to the last IMU sample, fusing what has arrived on the way
        (the online estimates, already handed out, stay what they were)."""
        self.delay_ns = 0
        return self._advance(track=False)

    def finish(self) -> list[Estimate]:
        """The remaining states; measurements stamped after the last IMU sample stay undecided."""
        self._pending = []
        steps = list(self._steps)
        following: list[_Step | None] = [*steps[1:], None]
        self._final.extend(self._after(step, nxt) for step, nxt in zip(steps, following, strict=True))
        self._steps.clear()
        return self.finalized()
