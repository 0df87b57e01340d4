"""``horizon``'s output predictor: the delayed filter's estimate carried to now through the buffered IMU.

The predictor integrates every new IMU sample with the filter's own nominal model
(DESIGN §3; zero-order hold over the interval that ends at the sample's stamp,
attitude of the step's start, the filter's current biases):

    a_w = R(q)(f − b_a) + g,   p ← p + v·dt + ½·a_w·dt²,   v ← v + a_w·dt,
    q ← q ⊗ Exp((ω − b_g)·dt)

(``R(q)`` is the IMU's orientation for the filters that take it as an input).  It
keeps its *raw* states ``(t, u, r, q)`` in gravity-free coordinates,
``u = v − g·τ`` and ``r = p − ½·g·τ²`` with ``τ = t − t_ref``, in which a step reads
``r ← r + u·dt + ½·R f̄·dt²``, ``u ← u + R f̄·dt`` (``f̄ = f − b_a``).  These dynamics
are equivariant under the Galilean maps

    G = (δR, c_u, c_r):   q ↦ δq ⊗ q,   u ↦ δR·u + c_u,   r ↦ δR·r + c_u·τ + c_r,

so the corrections of the delayed filter are one accumulated ``G`` (``corrected =
G(raw)``) instead of edits to every stored state: correcting the state at ``t_d``
corrects all later ones consistently, a velocity change moving the later positions
by ``Δv·(t − t_d)`` and an attitude change rotating the later velocity and position
increments.  When the delayed filter has stepped to ``t_d``, the corrected predictor
state there is pulled toward the filter's by per-step gains (PX4 EKF2's
``calcOutputStates`` time constants, ``g = dt / clamp(τ, dt, 10 s)``):

    p* = p_o + g_p (p_f − p_o),   v* = v_o + g_v (v_f − v_o),
    q* = Exp(g_att · Log(q_f ⊗ q_o⁻¹)) ⊗ q_o,

and ``G`` is composed with the map that sends the corrected state at ``t_d`` to that
target.  With every gain 1 (``τ ≤ dt``) the online state is exactly the delayed
filter's state propagated through the buffered samples with the filter's own
predict — what ``reprocess`` gives online — as long as the biases did not change
within the window (the samples were integrated with the biases of their time; PX4
does the same).  PX4's integral terms are left out: they cancel a predictor that
drifts from the filter, and this one integrates with the filter's model.

The online covariance is the delayed filter's carried over the window,
``P = Φ P_d Φᵀ + Q_w`` with ``(Φ, Q_w)`` the composition of the per-sample ``(F, Q)``
of the filter's model at the predictor's state, kept by a two-stack sliding window
(amortised O(1) per sample).  For a filter whose model is not one of the built-in
families the delayed filter's covariance is reported.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estwork.conventions import (
    gravity_w,
    quat_conjugate_single,
    quat_exp_single,
    quat_log_single,
    quat_multiply_single,
    quat_to_rotmat_single,
)
from estwork.errors import OosmError
from estwork.filters.base import Filter, ImuSample
from estwork.filters.layout import ACCEL_BIAS, ATTITUDE, GYRO_BIAS, LEVER_ARM, POSITION, VELOCITY
from estwork.filters.models import ins_F, ins_Q, seed_F, seed_Q
from estwork.filters.tuning import Tuning
from estwork.typing import FloatArray

__all__ = ["CovarianceWindow", "OutputPredictor"]

_I3 = np.eye(3)
_REBASE_STEPS = 400
"""Corrections between two re-anchorings of the raw states (keeps ``G`` near identity)."""


@dataclass(slots=True)
class _Raw:
    """One raw predictor state at ``t_ns`` (gravity-free coordinates, see the module docstring)."""

    t_ns: int
    u: FloatArray
    r: FloatArray
    q: FloatArray | None


class CovarianceWindow:
    """The composition of the affine covariance maps ``P ↦ F P Fᵀ + Q`` of a sliding window of steps.

    Two stacks (the classic sliding-window aggregation): new steps go onto the back,
    whose running composition is kept; the oldest leaves from the front, which holds
    the composition of each of its elements with everything after it in the front.
    Each step is composed a bounded number of times, and no inverse is taken.
    """

    def __init__(self, dim: int) -> None:
        self._dim = dim
        self._front: list[tuple[FloatArray, FloatArray]] = []  # suffix compositions, oldest last
        self._back: list[tuple[FloatArray, FloatArray]] = []  # the steps, oldest first
        self._back_F = np.eye(dim)
        self._back_Q = np.zeros((dim, dim))

    def __len__(self) -> int:
        return len(self._front) + len(self._back)

    def clear(self) -> None:
        """Forget every step."""
        self._front.clear()
        self._clear_back()

    def push(self, F: FloatArray, Q: FloatArray) -> None:
        """Append the newest step ``(F, Q)``, shapes (m, m)."""
        self._back.append((F, Q))
        self._back_F = F @ self._back_F  # later ∘ earlier: Φ = F Φ, Q_w = F Q_w Fᵀ + Q
        self._back_Q = F @ self._back_Q @ F.T + Q

    def pop(self) -> None:
        """Drop the oldest step."""
        if not self._front:
            F_acc, Q_acc = np.eye(self._dim), np.zeros((self._dim, self._dim))
            for F, Q in reversed(self._back):  # suffix compositions, newest first
                F_acc, Q_acc = F_acc @ F, F_acc @ Q @ F_acc.T + Q_acc
                self._front.append((F_acc, Q_acc))
            self._clear_back()
        if self._front:
            self._front.pop()

    def _clear_back(self) -> None:
        """Empty the back stack."""
        self._back.clear()
        self._back_F = np.eye(self._dim)
        self._back_Q = np.zeros((self._dim, self._dim))

    def propagate(self, P: FloatArray) -> FloatArray:
        """``Φ P Φᵀ + Q_w`` over the whole window, shape (m, m)."""
        if self._front:
            F_f, Q_f = self._front[-1]
            P = F_f @ P @ F_f.T + Q_f
        out: FloatArray = self._back_F @ P @ self._back_F.T + self._back_Q
        return 0.5 * (out + out.T)


class OutputPredictor:
    """The delayed filter's state carried to the newest IMU sample (see the module docstring).

    Args:
        filt: The delayed filter (position and velocity blocks required).
    """

    def __init__(self, filt: Filter) -> None:
        if POSITION not in filt.blocks or VELOCITY not in filt.blocks:
            msg = f"horizon's output predictor needs position and velocity states; {filt.name!r} has none"
            raise OosmError(msg)
        self.filt = filt
        tuning = getattr(filt, "tuning", None)
        self._tuning = tuning if isinstance(tuning, Tuning) else None
        self._g_w = gravity_w() if self._tuning is None else gravity_w(self._tuning.gravity_mps2)
        self._attitude = ATTITUDE in filt.blocks
        self._family = _model_family(filt) if self._tuning is not None else None
        self._window = CovarianceWindow(len(filt.cov_names))
        self._raw: list[_Raw] = []
        self._head = 0  # index of the oldest raw state still needed (a list with a moving head)
        self._t_ref_ns = 0
        self._dq = np.array([0.0, 0.0, 0.0, 1.0])
        self._dR = _I3.copy()
        self._c_u = np.zeros(3)
        self._c_r = np.zeros(3)
        self._corrections = 0
        self.reset()

    # ------------------------------------------------------------------ coordinates

    def _tau(self, t_ns: int) -> float:
        return (t_ns - self._t_ref_ns) * 1e-9

    def _to_raw(self, t_ns: int, p: FloatArray, v: FloatArray, q: FloatArray | None) -> _Raw:
        tau = self._tau(t_ns)
        return _Raw(t_ns, v - self._g_w * tau, p - 0.5 * self._g_w * tau * tau, q)

    def _corrected(self, raw: _Raw) -> tuple[FloatArray, FloatArray, FloatArray | None]:
        """``G(raw)`` as ``(p, v, q)`` [m, m/s, xyzw]."""
        tau = self._tau(raw.t_ns)
        u = self._dR @ raw.u + self._c_u
        r = self._dR @ raw.r + self._c_u * tau + self._c_r
        q = None
        if raw.q is not None:
            q = quat_multiply_single(self._dq, raw.q)
            q = q / np.linalg.norm(q)
        return r + 0.5 * self._g_w * tau * tau, u + self._g_w * tau, q

    def _filter_pvq(self) -> tuple[FloatArray, FloatArray, FloatArray | None]:
        x, b = self.filt.estimate().x, self.filt.blocks
        q = x[b[ATTITUDE]].copy() if self._attitude else None
        return x[b[POSITION]].copy(), x[b[VELOCITY]].copy(), q

    # ------------------------------------------------------------------ public

    def reset(self) -> None:
        """Start again from the filter's state (the filter is at the present)."""
        t_ns = self.filt.t_ns
        self._t_ref_ns = t_ns
        self._dq = np.array([0.0, 0.0, 0.0, 1.0])
        self._dR = _I3.copy()
        self._c_u = np.zeros(3)
        self._c_r = np.zeros(3)
        self._raw = [self._to_raw(t_ns, *self._filter_pvq())]
        self._head = 0
        self._window.clear()

    @property
    def t_ns(self) -> int:
        """Time of the newest predictor state [ns]."""
        return self._raw[-1].t_ns

    def state(self) -> tuple[FloatArray, FloatArray, FloatArray | None]:
        """The online ``(p_wb [m], v_wb [m/s], q_wb (xyzw) or None)`` at :attr:`t_ns`.

        Shapes (3,), (3,), (4,).
        """
        return self._corrected(self._raw[-1])

    def covariance(self, P_d: FloatArray) -> FloatArray:
        """The filter's covariance ``P_d`` (at the oldest buffered state) carried to now, shape (m, m)."""
        if self._family is None:
            return P_d
        return self._window.propagate(P_d)

    def step(self, imu: ImuSample) -> None:
        """Integrate one sample with the filter's model and its current biases."""
        last = self._raw[-1]
        dt_s = (imu.t_ns - last.t_ns) * 1e-9
        if dt_s <= 0:
            return
        x, b = self.filt.estimate().x, self.filt.blocks
        b_a = x[b[ACCEL_BIAS]] if ACCEL_BIAS in b else np.zeros(3)
        b_g = x[b[GYRO_BIAS]] if GYRO_BIAS in b else np.zeros(3)
        if last.q is not None:
            R_wb_raw = quat_to_rotmat_single(last.q)
            q = quat_multiply_single(last.q, quat_exp_single((imu.omega_b - b_g) * dt_s))
            q = q / np.linalg.norm(q)
        elif imu.q_wb is not None:
            # the orientation is an input: the corrections never rotate it (δR stays I)
            R_wb_raw, q = quat_to_rotmat_single(np.asarray(imu.q_wb)), None
        else:
            msg = f"horizon: filter {self.filt.name!r} has no attitude state and the IMU gives none"
            raise OosmError(msg)
        a_raw = R_wb_raw @ (imu.f_b - b_a)  # a_w − g in raw coordinates
        r = last.r + last.u * dt_s + 0.5 * a_raw * dt_s * dt_s  # r' = r + u dt + ½ R f̄ dt²
        u = last.u + a_raw * dt_s  # u' = u + R f̄ dt
        self._raw.append(_Raw(imu.t_ns, u, r, q))
        if self._family is not None:
            self._window.push(*self._transition(last, imu, b_a, b_g, dt_s))

    def correct(self, gain_p: float, gain_v: float, gain_att: float) -> None:
        """Pull the predictor toward the delayed filter, which has just stepped to its ``t_ns``.

        Args:
            gain_p: Fraction of the position error corrected, in (0, 1].
            gain_v: Fraction of the velocity error corrected, in (0, 1].
            gain_att: Fraction of the attitude error corrected, in (0, 1].
        """
        t_d = self.filt.t_ns
        while self._head < len(self._raw) - 1 and self._raw[self._head].t_ns < t_d:
            self._head += 1
            self._window.pop()
        if self._head > 64:  # drop what the head has passed, now and then
            del self._raw[: self._head]
            self._head = 0
        ref = self._raw[self._head]
        if ref.t_ns != t_d:
            return
        p_o, v_o, q_o = self._corrected(ref)
        p_f, v_f, q_f = self._filter_pvq()
        tau = self._tau(t_d)
        u_o, r_o = v_o - self._g_w * tau, p_o - 0.5 * self._g_w * tau * tau
        u_t = u_o + gain_v * (v_f - v_o)  # v* = v_o + g_v (v_f − v_o)
        r_t = r_o + gain_p * (p_f - p_o)  # p* = p_o + g_p (p_f − p_o)
        dq_c = np.array([0.0, 0.0, 0.0, 1.0])
        if q_o is not None and q_f is not None:
            dtheta_w = quat_log_single(quat_multiply_single(q_f, quat_conjugate_single(q_o)))
            dq_c = quat_exp_single(gain_att * dtheta_w)  # q* = Exp(g δθ_w) ⊗ q_o
        R_c = quat_to_rotmat_single(dq_c)
        c_u = u_t - R_c @ u_o  # the map C sends the corrected state at t_d to the target
        c_r = r_t - R_c @ r_o - c_u * tau
        self._dq = quat_multiply_single(dq_c, self._dq)  # G ← C ∘ G
        self._dq /= np.linalg.norm(self._dq)
        self._dR = R_c @ self._dR
        self._c_u = R_c @ self._c_u + c_u
        self._c_r = R_c @ self._c_r + c_r
        self._corrections += 1
        if self._corrections % _REBASE_STEPS == 0:
            self._rebase()

    # ------------------------------------------------------------------ internals

    def _rebase(self) -> None:
        """Re-anchor: raw := G(raw) with ``t_ref`` at the oldest state, ``G`` := identity."""
        states = [(raw.t_ns, *self._corrected(raw)) for raw in self._raw[self._head :]]
        self._t_ref_ns = states[0][0]
        self._dq = np.array([0.0, 0.0, 0.0, 1.0])
        self._dR = _I3.copy()
        self._c_u = np.zeros(3)
        self._c_r = np.zeros(3)
        self._raw = [self._to_raw(t, p, v, q) for t, p, v, q in states]
        self._head = 0

    def _transition(
        self, last: _Raw, imu: ImuSample, b_a: FloatArray, b_g: FloatArray, dt_s: float
    ) -> tuple[FloatArray, FloatArray]:
        """``(F, Q)`` of the filter's model over one step from the (corrected) state ``last``."""
        assert self._tuning is not None  # only called when the family is known
        proc = self._tuning.process
        if self._family == "ins":
            _, _, q = self._corrected(last)
            assert q is not None  # the INS family has an attitude state
            x_nom = np.concatenate([np.zeros(6), q, b_a, b_g])
            return ins_F(x_nom, imu.omega_b, imu.f_b, dt_s), ins_Q(dt_s, proc)
        n = len(self.filt.cov_names)
        bias = ACCEL_BIAS in self.filt.cov_blocks
        lever = LEVER_ARM in self.filt.cov_blocks
        R_wb = quat_to_rotmat_single(np.asarray(imu.q_wb))
        return seed_F(n, R_wb, dt_s, bias=bias), seed_Q(n, dt_s, proc, bias=bias, lever=lever)


_INS_COV: tuple[str, ...] = ("px", "py", "pz", "vx", "vy", "vz", "thx", "thy", "thz")
_INS_COV += ("bax", "bay", "baz", "bgx", "bgy", "bgz")
_SEED_COVS = (
    ("px", "py", "pz", "vx", "vy", "vz"),
    ("px", "py", "pz", "vx", "vy", "vz", "bax", "bay", "baz"),
    ("px", "py", "pz", "vx", "vy", "vz", "bax", "bay", "baz", "lx", "ly", "lz"),
)


def _model_family(filt: Filter) -> str | None:
    """``ins`` or ``seed`` for the built-in models (by their covariance layout), else None."""
    names = tuple(filt.cov_names)
    if names == _INS_COV and ATTITUDE in filt.blocks:
        return "ins"
    if names in _SEED_COVS and ATTITUDE not in filt.blocks:
        return "seed"
    return None
