"""``horizon``: PX4 EKF2 style — the filter runs on a delayed horizon, an output predictor brings it to now.

The filter is fed the IMU samples ``delay`` behind the newest one, so every
measurement whose lag is at most ``delay`` has arrived before the filter reaches
its stamp and is fused in stamp order (the IMU step that spans the stamp is split,
as ``reprocess`` does): the delayed filter is exactly the stamp-ordered filter, and
its states are the delay-compensated output.  ``delay`` starts at ``delay_s`` and
grows to the largest lag seen (at most ``horizon_s``; older measurements are counted
too late); a measurement that arrives later than the current delay is fused at the
filter's time (late, once) and the filter then waits until it runs that far behind.

The online estimate is the output predictor's: position, velocity (and attitude,
when the filter estimates one) integrated with every new IMU sample,

    q ← q ⊗ Exp((ω − b_g)·dt + δθ_corr),   a = R(q)(f − b_a) + g,
    p ← p + v·dt + ½·a·dt²,   v ← v + a·dt,

with the biases of the delayed filter, and pulled toward the delayed filter by
PX4's complementary correction (``Ekf::calcOutputStates``; recalled, not verified
here): when the delayed filter has stepped to ``t_d``, the errors against the
predictor's stored state at ``t_d`` give

    e_v = v_filter − v_out(t_d),  e_p = p_filter − p_out(t_d),
    g_v = dt / clamp(tau_vel_s, dt, 10),  g_p = dt / clamp(tau_pos_s, dt, 10),
    Δv = e_v·g_v + (Σ e_v)·g_v²·0.1,  Δp = e_p·g_p + (Σ e_p)·g_p²·0.1,

(PX4 adds Δp to the stored positions; here each also gets Δv·(t − t_d), the velocity
change carried through the kinematics)

added to every stored predictor state newer than ``t_d`` and to the current one
(a PD-like loop tuned for about 5 % overshoot); the attitude error
``δθ = Log(q_out(t_d)⁻¹ ⊗ q_filter)`` (body frame) is fed into the next steps' delta angles
as ``δθ_corr = δθ · ½·dt/delay``.  Without an attitude state (``ekf``: the IMU's
orientation is an input) the predictor takes the sample's orientation.  When the
delay is zero the filter is at the present and the online estimate is the filter's.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from estwork.conventions import gravity_w, quat_multiply_single, quat_to_rotmat_single
from estwork.errors import OosmError
from estwork.filters.base import Estimate, Filter, ImuSample, Measurement
from estwork.filters.layout import ACCEL_BIAS, ATTITUDE, GYRO_BIAS, POSITION, VELOCITY
from estwork.oosm.base import Strategy, StrategyOptions, Update
from estwork.oosm.gate import Gate
from estwork.oosm.registry import register_strategy
from estwork.typing import FloatArray

__all__ = ["Horizon", "HorizonOptions"]

_GRAVITY_W = gravity_w()


@dataclass(frozen=True, slots=True)
class HorizonOptions(StrategyOptions):
    """Options of ``horizon``.

    Attributes:
        horizon_s: Largest delay the filter may run behind [s]; older measurements are too late.
        delay_s: Delay the filter starts at [s] (it grows to the largest lag seen).
        tau_vel_s: Time constant of the output predictor's velocity correction [s] (PX4 EKF2_TAU_VEL).
        tau_pos_s: Time constant of its position correction [s] (PX4 EKF2_TAU_POS).
    """

    horizon_s: float = 0.5
    delay_s: float = 0.0
    tau_vel_s: float = 0.25
    tau_pos_s: float = 0.25


def _exp(phi: FloatArray) -> FloatArray:
    """Unit quaternion (x, y, z, w) of the rotation vector ``phi`` [rad]."""
    angle = float(np.linalg.norm(phi))
    if angle < 1e-12:
        return np.array([0.5 * phi[0], 0.5 * phi[1], 0.5 * phi[2], 1.0])
    axis = phi / angle
    s = np.sin(0.5 * angle)
    return np.array([axis[0] * s, axis[1] * s, axis[2] * s, np.cos(0.5 * angle)])


def _log(q: FloatArray) -> FloatArray:
    """Rotation vector [rad] of the unit quaternion ``q`` (x, y, z, w), shortest way."""
    if q[3] < 0:
        q = -q
    v = q[:3]
    s = float(np.linalg.norm(v))
    if s < 1e-12:
        return 2.0 * v
    out: FloatArray = v * (2.0 * np.arctan2(s, q[3]) / s)
    return out


@dataclass(slots=True)
class _Output:
    """One output-predictor state."""

    t_ns: int
    p: FloatArray
    v: FloatArray
    q: FloatArray | None


@register_strategy("horizon", options=HorizonOptions)
class Horizon(Strategy[HorizonOptions]):
    """Delayed-horizon filter with a PX4-style output predictor."""

    produces_compensated = True

    def __init__(self, filt: Filter, gate: Gate, options: HorizonOptions) -> None:
        super().__init__(filt, gate, options)
        if not options.horizon_s > 0 or not 0 <= options.delay_s <= options.horizon_s:
            msg = f"horizon needs 0 <= delay_s <= horizon_s and horizon_s > 0, got {options}"
            raise OosmError(msg)
        if not (options.tau_vel_s > 0 and options.tau_pos_s > 0):
            msg = f"horizon time constants must be positive, got {options}"
            raise OosmError(msg)
        if POSITION not in filt.blocks or VELOCITY not in filt.blocks:
            msg = f"horizon's output predictor needs position and velocity states; {filt.name!r} has none"
            raise OosmError(msg)
        self.horizon_ns = round(options.horizon_s * 1e9)
        self.delay_ns = round(options.delay_s * 1e9)
        self._imu: deque[ImuSample] = deque()
        self._pending: list[Measurement] = []
        self._final: list[Estimate] = []
        self._history: deque[_Output] = deque()
        self._now_ns = filt.t_ns
        self._out = self._from_filter()
        self._dtheta_corr = np.zeros(3)
        self._vel_integ = np.zeros(3)
        self._pos_integ = np.zeros(3)

    # ------------------------------------------------------------------ output predictor

    def _from_filter(self) -> _Output:
        x = self.filt.estimate().x
        b = self.filt.blocks
        q = x[b[ATTITUDE]].copy() if ATTITUDE in b else None
        return _Output(self.filt.t_ns, x[b[POSITION]].copy(), x[b[VELOCITY]].copy(), q)

    def _predict_output(self, imu: ImuSample) -> None:
        out = self._out
        dt_s = (imu.t_ns - out.t_ns) * 1e-9
        if dt_s <= 0:
            return
        x, b = self.filt.estimate().x, self.filt.blocks
        b_a = x[b[ACCEL_BIAS]] if ACCEL_BIAS in b else np.zeros(3)
        if out.q is not None:
            b_g = x[b[GYRO_BIAS]] if GYRO_BIAS in b else np.zeros(3)
            dq = _exp((imu.omega_b - b_g) * dt_s + self._dtheta_corr)
            q = quat_multiply_single(out.q, dq)
            q = q / np.linalg.norm(q)
        elif imu.q_wb is not None:
            q = None
        else:
            msg = f"horizon: filter {self.filt.name!r} has no attitude state and the IMU gives none"
            raise OosmError(msg)
        R_wb = quat_to_rotmat_single(q if q is not None else np.asarray(imu.q_wb))
        a_w = R_wb @ (imu.f_b - b_a) + _GRAVITY_W
        p = out.p + out.v * dt_s + 0.5 * a_w * dt_s * dt_s
        v = out.v + a_w * dt_s
        self._out = _Output(imu.t_ns, p, v, q)
        self._history.append(_Output(imu.t_ns, p.copy(), v.copy(), None if q is None else q.copy()))

    def _correct_output(self, dt_s: float) -> None:
        """PX4's complementary correction after the delayed filter stepped to its time."""
        t_d = self.filt.t_ns
        while self._history and self._history[0].t_ns < t_d:
            self._history.popleft()
        if not self._history or self._history[0].t_ns != t_d:
            return
        ref = self._history[0]
        x, b = self.filt.estimate().x, self.filt.blocks
        e_v = x[b[VELOCITY]] - ref.v
        e_p = x[b[POSITION]] - ref.p
        o = self.options
        g_v = dt_s / min(max(o.tau_vel_s, dt_s), 10.0)
        g_p = dt_s / min(max(o.tau_pos_s, dt_s), 10.0)
        self._vel_integ += e_v
        self._pos_integ += e_p
        dv = e_v * g_v + self._vel_integ * g_v * g_v * 0.1
        dp = e_p * g_p + self._pos_integ * g_p * g_p * 0.1
        for h in self._history:  # a velocity change moves the later positions too: Δv·(t − t_d)
            h.v += dv
            h.p += dp + dv * ((h.t_ns - t_d) * 1e-9)
        self._out.v = self._out.v + dv
        self._out.p = self._out.p + dp + dv * ((self._out.t_ns - t_d) * 1e-9)
        if ref.q is not None and ATTITUDE in b:
            q_f = x[b[ATTITUDE]]
            conj = np.array([-ref.q[0], -ref.q[1], -ref.q[2], ref.q[3]])
            delay_s = max((self._now_ns - t_d) * 1e-9, dt_s)
            self._dtheta_corr = _log(quat_multiply_single(conj, q_f)) * (0.5 * dt_s / delay_s)

    # ------------------------------------------------------------------ delayed filter

    def _advance(self) -> list[Update]:
        """Run the filter over the buffered samples up to ``now − delay``, fusing in stamp order."""
        out: list[Update] = []
        limit = self._now_ns - self.delay_ns
        while self._imu and self._imu[0].t_ns <= limit:
            imu = self._imu.popleft()
            t_before = self.filt.t_ns
            self._pending.sort(key=lambda z: (z.t_ns, z.t_recv_ns))
            while self._pending and self._pending[0].t_ns < imu.t_ns:
                z = self._pending.pop(0)
                if z.t_ns > self.filt.t_ns:
                    self.filt.predict(imu.at(z.t_ns))  # split the step at the stamp
                out.append((z, self._apply(z).innovation))
            if imu.t_ns > self.filt.t_ns:
                self.filt.predict(imu)
            # the state at an IMU stamp is the one before measurements of that stamp (as in reprocess)
            self._final.append(self.filt.estimate())
            while self._pending and self._pending[0].t_ns == imu.t_ns:
                out.append((self._pending[0], self._apply(self._pending.pop(0)).innovation))
            self._correct_output((imu.t_ns - t_before) * 1e-9)
        return out

    def on_imu(self, imu: ImuSample) -> list[Update]:
        """Step the output predictor to the sample, then the delayed filter up to its horizon."""
        self._now_ns = imu.t_ns
        self._imu.append(imu)
        self._predict_output(imu)
        out = self._advance()
        if not self._imu:  # the filter is at the present: nothing to predict
            self._out = self._from_filter()
            self._history.clear()
            self._vel_integ[:] = 0.0
            self._pos_integ[:] = 0.0
            self._dtheta_corr[:] = 0.0
        return out

    def on_measurement(self, z: Measurement) -> list[Update]:
        """Wait for the horizon to pass the stamp; a measurement later than the delay grows it."""
        lag_ns = self._now_ns - z.t_ns
        if lag_ns > self.horizon_ns:
            self.counts.too_late += 1
            return []
        self.delay_ns = max(self.delay_ns, lag_ns)
        if z.t_ns >= self.filt.t_ns:
            self._pending.append(z)
            return []
        return [(z, self._apply(z).innovation)]  # later than the delay was: fused now, once

    def estimate(self) -> Estimate:
        """The output predictor's state (the filter's other states and its covariance) at now."""
        est = self.filt.estimate()
        if not self._imu:
            return est
        x, b = est.x.copy(), self.filt.blocks
        x[b[POSITION]] = self._out.p
        x[b[VELOCITY]] = self._out.v
        if self._out.q is not None and ATTITUDE in b:
            x[b[ATTITUDE]] = self._out.q
        return Estimate(self._out.t_ns, x, est.P)

    def finalized(self) -> list[Estimate]:
        """The delayed filter's states since the last call (they no longer change)."""
        out, self._final = self._final, []
        return out

    def finish(self) -> list[Estimate]:
        """The remaining states; measurements the horizon never reached are counted too late."""
        self.counts.too_late += len(self._pending)
        self._pending = []
        return self.finalized()
