"""``horizon``'s output predictor: the delayed filter's estimate carried to now through the buffered IMU.

The predictor integrates every new IMU sample with the filter's own nominal model
(DESIGN §3; zero-order hold over the interval that ends at the sample's stamp, the
specific force in the body frame of that stamp, the filter's current biases):

    q' = q ⊗ Exp((ω − b_g)·dt),   a_w = R(q')(f − b_a) + g,
    p ← p + v·dt + ½·a_w·dt²,   v ← v + a_w·dt,   q ← q'

(``R(q')`` is the sample's own orientation for the filters that take it as an input).  It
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
does the same).  At full gain a step of the delayed filter that only predicted needs
no correction (the predictor integrated that sample with the same model, and with
the same biases unless an update changed them since):
:class:`~estwork.oosm.horizon.Horizon` corrects only after an update, and
:meth:`OutputPredictor.advance` just drops what the filter has passed.
PX4's integral terms are left out: they cancel a predictor that drifts from the
filter, and this one integrates with the filter's model.

The states and maps are tuples of Python floats (``conventions``' plain-float
helpers): a step makes no small arrays.  For the built-in families the covariance
work, and the INS family's whole step, run compiled
(:mod:`estwork.oosm.covariance_window`: the same plain-float helpers and
:func:`raw_step`, compiled as they are, and the block-structured ``F P Fᵀ`` of
:mod:`estwork.filters.transitions` that the compiled replay kernels use).

The online covariance is the delayed filter's carried over the window,
``P = Φ P_d Φᵀ + Q_w`` with ``(Φ, Q_w)`` the composition of the per-sample ``(F, Q)``
of the filter's model, each ``F`` evaluated at the predictor's (corrected) state
when the sample arrived: the covariance of the online state if the window's samples
were propagated with the filter's own linearisation, what the online NEES measures.
It is carried, not recomposed: each new sample maps it, ``P ← F P Fᵀ + Q``; a step of
the delayed filter that only predicted leaves it (the filter's own ``F`` for that
sample differs from the window's only by where it was linearised); a step that
updated the filter adds the change ``D`` of ``P_d`` beyond the window's prediction,
carried to now, ``P ← P + Φ D Φᵀ``; and every two window lengths, at most every
``_INS_ANCHOR_STEPS`` steps (INS family; the seed family's ``F`` are the filter's
exactly, only round-off is cleared, every ``_ANCHOR_STEPS``) it is propagated afresh
from ``P_d`` through the window, so the linearisation differences never build up: each
``Φ D Φᵀ`` carries the difference between the filter's and the window's ``F`` of the
steps passed, amplified over the rest of the window, and over 360 steps of a 0.9 s
window they reach 70 % of an entry (40 steps: 2 %).  With the seed family this equals
``Φ P_d Φᵀ + Q_w`` to round-off; with the INS family to about 1e-2 of the variances
for a 0.1 s window, 3e-2 for 0.9 s (tests/oosm).  For a filter whose model is not one of the built-in
families the delayed filter's covariance is reported.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from estwork.conventions import (
    Mat3f,
    Quatf,
    Vec3f,
    gravity_w,
    mat3_multiply_floats,
    quat_exp_floats,
    quat_log_floats,
    quat_multiply_floats,
    quat_normalize_floats,
    quat_to_rotmat_floats,
)
from estwork.errors import OosmError
from estwork.filters.base import Filter, ImuSample
from estwork.filters.layout import ACCEL_BIAS, ATTITUDE, GYRO_BIAS, LEVER_ARM, POSITION, VELOCITY
from estwork.filters.models import force_aligned_B_floats, force_aligned_force_floats, ins_Q, seed_Q
from estwork.filters.tuning import Tuning
from estwork.typing import FloatArray

__all__ = ["OutputPredictor"]

_REBASE_NS = 10_000_000_000
"""Span of the raw states' time origin after which they are re-anchored [ns] (keeps ``τ`` small)."""

_COMPACT = 64
"""Raw states the head has passed before they are dropped from the list (amortised)."""

_CACHE = 64
"""Step lengths whose ``Q`` is kept (steps split at measurement stamps)."""

_ROWS = 128
"""Rows of the window's step arrays to start with (doubled when the window outgrows them)."""

_ANCHOR_STEPS = 1000
"""Steps of the delayed filter between two full propagations of its covariance over the window, for the
seed family (whose ``F`` is the filter's exactly: only round-off to clear)."""

_INS_ANCHOR_STEPS = 40
"""The INS family's: every two window lengths, at most this many steps (its ``F`` are linearised at
the predictor's states, which later updates move; a compiled propagation over a window of ``w``
samples costs about ``0.2 w`` µs)."""

_IDENTITY: Mat3f = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
_ZERO: Vec3f = (0.0, 0.0, 0.0)
_UNIT: Quatf = (0.0, 0.0, 0.0, 1.0)


def _mat_vec(R: Mat3f, v: Vec3f) -> Vec3f:
    """``R v`` (row-major ``R``)."""
    return (
        R[0] * v[0] + R[1] * v[1] + R[2] * v[2],
        R[3] * v[0] + R[4] * v[1] + R[5] * v[2],
        R[6] * v[0] + R[7] * v[1] + R[8] * v[2],
    )


RawPV = tuple[float, float, float, float, float, float]
"""The raw velocity and position ``(u, r)`` of a predictor state."""


def raw_step(s: tuple[float, ...], R_raw: Mat3f, f_bar: Vec3f, dt_s: float) -> RawPV:
    """The raw ``(u, r)`` after the state ``s`` over a step of ``dt_s`` [s] with ``R f̄`` held.

    ``u' = u + R f̄ dt``, ``r' = r + u dt + ½ R f̄ dt²`` (plain floats; compiled as it is by
    :mod:`estwork.oosm.covariance_window`).
    """
    f0, f1, f2 = f_bar
    a0 = R_raw[0] * f0 + R_raw[1] * f1 + R_raw[2] * f2  # a_w − g in raw coordinates
    a1 = R_raw[3] * f0 + R_raw[4] * f1 + R_raw[5] * f2
    a2 = R_raw[6] * f0 + R_raw[7] * f1 + R_raw[8] * f2
    u0, u1, u2 = s[0], s[1], s[2]
    h = 0.5 * dt_s * dt_s
    return (
        u0 + a0 * dt_s,
        u1 + a1 * dt_s,
        u2 + a2 * dt_s,
        s[3] + u0 * dt_s + a0 * h,
        s[4] + u1 * dt_s + a1 * h,
        s[5] + u2 * dt_s + a2 * h,
    )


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
        view: Callable[[], tuple[int, FloatArray, FloatArray]] | None = getattr(filt, "estimate_arrays", None)
        self._view = view if view is not None else self._estimate_view
        tuning = getattr(filt, "tuning", None)
        self._tuning = tuning if isinstance(tuning, Tuning) else None
        g_w = gravity_w() if self._tuning is None else gravity_w(self._tuning.gravity_mps2)
        self._g: Vec3f = (float(g_w[0]), float(g_w[1]), float(g_w[2]))
        b = filt.blocks
        self._p, self._v = b[POSITION], b[VELOCITY]
        self._q, self._b_a, self._b_g = b.get(ATTITUDE), b.get(ACCEL_BIAS), b.get(GYRO_BIAS)
        self._family = _model_family(filt) if self._tuning is not None else None
        self._force_aligned = (  # the seed family's bias model (the INS has its own attitude)
            self._family == "seed"
            and self._tuning is not None
            and self._tuning.imu_orientation == "force_aligned"
        )
        m = len(filt.cov_names)
        self._m = m
        # the step into each raw state, row k for self._t[k] (estwork.oosm.covariance_window)
        self._blk, self._qw, self._dt_col = np.zeros((0, 0)), np.zeros((0, m, m)), 0
        if self._family is not None:  # numba, only where a covariance is carried
            from estwork.jit import start_numba
            from estwork.oosm import covariance_window

            start_numba()
            self._cw = covariance_window
            self._blk, self._qw = np.zeros((_ROWS, covariance_window.ROW)), np.zeros((_ROWS, m, m))
            self._dt_col = covariance_window.DT
        self._seed_bias = ACCEL_BIAS in filt.cov_blocks
        self._seed_lever = LEVER_ARM in filt.cov_blocks
        self._steps: dict[float, FloatArray] = {}  # dt → Q
        self._t: list[int] = []  # raw states' stamps [ns]
        self._s: list[tuple[float, ...]] = []  # raw states (u, r[, q]): 6 or 10 floats
        self._W, self._M = np.zeros((3, 16, 16)), np.zeros((8, 3, 3))  # the kernels' scratch
        self._T, self._D = np.zeros((m, m)), np.zeros((m, m))
        self._P_buf = np.zeros((m, m))
        self._P: FloatArray | None = None  # the online covariance at the newest state (None: to anchor)
        self._P_d: FloatArray | None = None  # the delayed filter's covariance when it was last seen
        self._since_anchor = 0
        self._head = 0  # index of the oldest raw state still needed (a list with a moving head)
        self._t_ref_ns = 0
        self._dq: Quatf = _UNIT
        self._dR: Mat3f = _IDENTITY
        self._c_u: Vec3f = _ZERO
        self._c_r: Vec3f = _ZERO
        if self._family is not None:
            self._warm()
        self.reset()

    def _warm(self) -> None:
        """Compile the window's kernels now (or load them from numba's cache), with the argument
        types of the real calls, so that the replay's time does not include it.  On scratch
        arrays and empty row ranges: nothing of the predictor changes."""
        m, cw = self._m, self._cw
        P, Q, P_d, T, D = (np.zeros((m, m)) for _ in range(5))
        blk, qw = np.zeros((2, cw.ROW)), np.zeros((2, m, m))
        W, M = np.zeros_like(self._W), np.zeros_like(self._M)
        ins = self._family == "ins"
        if ins:
            cw.ins_step(P, False, (*_ZERO, *_ZERO, *_UNIT), _UNIT, _ZERO, _ZERO, 0.01, Q, blk, qw, 0, W, M)
        else:
            cw.seed_step(P, False, _IDENTITY, 0.01, Q, blk, qw, 0, m, W, M)
        cw.anchor(P, P_d, blk, qw, 1, 1, ins, W, M)
        cw.follow(P, P_d, P_d.copy(), blk, qw, 1, 1, 1, ins, T, D, W, M)

    # ------------------------------------------------------------------ coordinates

    def _estimate_view(self) -> tuple[int, FloatArray, FloatArray]:
        est = self.filt.estimate()
        return est.t_ns, est.x, est.P

    def _to_raw(self, t_ns: int, p: Vec3f, v: Vec3f, q: Quatf | None) -> tuple[float, ...]:
        tau = (t_ns - self._t_ref_ns) * 1e-9
        gx, gy, gz = self._g
        h = 0.5 * tau * tau
        raw = (v[0] - gx * tau, v[1] - gy * tau, v[2] - gz * tau, p[0] - gx * h, p[1] - gy * h, p[2] - gz * h)
        return raw if q is None else raw + q

    def _corrected(self, t_ns: int, s: tuple[float, ...]) -> tuple[Vec3f, Vec3f, Quatf | None]:
        """``G(raw)`` as ``(p [m], v [m/s], q (xyzw) or None)``."""
        tau = (t_ns - self._t_ref_ns) * 1e-9
        h = 0.5 * tau * tau
        d0, d1, d2, d3, d4, d5, d6, d7, d8 = self._dR
        cu0, cu1, cu2 = self._c_u
        cr0, cr1, cr2 = self._c_r
        gx, gy, gz = self._g
        u0, u1, u2, r0, r1, r2 = s[0], s[1], s[2], s[3], s[4], s[5]
        v = (
            d0 * u0 + d1 * u1 + d2 * u2 + cu0 + gx * tau,
            d3 * u0 + d4 * u1 + d5 * u2 + cu1 + gy * tau,
            d6 * u0 + d7 * u1 + d8 * u2 + cu2 + gz * tau,
        )
        p = (
            d0 * r0 + d1 * r1 + d2 * r2 + cu0 * tau + cr0 + gx * h,
            d3 * r0 + d4 * r1 + d5 * r2 + cu1 * tau + cr1 + gy * h,
            d6 * r0 + d7 * r1 + d8 * r2 + cu2 * tau + cr2 + gz * h,
        )
        if self._q is None:
            return p, v, None
        return p, v, quat_normalize_floats(quat_multiply_floats(self._dq, (s[6], s[7], s[8], s[9])))

    def _filter_pvq(self) -> tuple[Vec3f, Vec3f, Quatf | None]:
        xs = self._view()[1].tolist()
        p, v = xs[self._p], xs[self._v]
        q = None if self._q is None else xs[self._q]
        return (p[0], p[1], p[2]), (v[0], v[1], v[2]), None if q is None else (q[0], q[1], q[2], q[3])

    # ------------------------------------------------------------------ public

    def reset(self) -> None:
        """Start again from the filter's state (the filter is at the present)."""
        t_ns = self.filt.t_ns
        self._t_ref_ns = t_ns
        self._dq, self._dR, self._c_u, self._c_r = _UNIT, _IDENTITY, _ZERO, _ZERO
        self._t = [t_ns]
        self._s = [self._to_raw(t_ns, *self._filter_pvq())]
        if self._family is not None:
            self._blk[0, self._dt_col] = 0.0  # no step into the first state
        self._head = 0
        P_d = self._view()[2]
        self._P_buf[:] = P_d
        self._P, self._P_d, self._since_anchor = self._P_buf, P_d.copy(), 0

    @property
    def t_ns(self) -> int:
        """Time of the newest predictor state [ns]."""
        return self._t[-1]

    def state(self) -> tuple[Vec3f, Vec3f, Quatf | None]:
        """The online ``(p_wb [m], v_wb [m/s], q_wb (xyzw, unit) or None)`` at :attr:`t_ns`."""
        return self._corrected(self._t[-1], self._s[-1])

    def covariance(self, P_d: FloatArray) -> FloatArray:
        """The online covariance at :attr:`t_ns`, shape (m, m) (see the module docstring).

        Args:
            P_d: The delayed filter's covariance now, shape (m, m) (reported as it is for a
                filter of no built-in family).
        """
        if self._family is None:
            return P_d
        if self._P is None:
            self._anchor(P_d, self._head)
        assert self._P is not None
        return self._P

    def step(self, imu: ImuSample) -> None:
        """Integrate one sample with the filter's model and its current biases."""
        dt_s = (imu.t_ns - self._t[-1]) * 1e-9
        if dt_s <= 0:
            return
        s = self._s[-1]
        xs = self._view()[1].tolist()
        f_b = f0, f1, f2 = imu.f_b.tolist()
        if self._b_a is not None:
            b_a = xs[self._b_a]
            if self._force_aligned:  # f̄ = f − f̂ f̂ᵀ b_a (the seed model's force-aligned orientation)
                f0, f1, f2 = force_aligned_force_floats(f_b, b_a)
            else:
                f0, f1, f2 = f0 - b_a[0], f1 - b_a[1], f2 - b_a[2]  # f̄ = f − b_a
        f_bar = (f0, f1, f2)
        if self._q is None:
            if imu.q_wb is None:
                msg = f"horizon: filter {self.filt.name!r} has no attitude state and the IMU gives none"
                raise OosmError(msg)
            # the orientation is an input: the corrections never rotate it (δR stays I)
            x, y, z, w = imu.q_wb.tolist()
            R_wb = quat_to_rotmat_floats((x, y, z, w))
            self._append(imu.t_ns, s, R_wb, f_bar, dt_s, ())
            if self._family == "seed":  # F's bias blocks −½dt² B, −dt B (B = R: seed_bias_matrix)
                B = force_aligned_B_floats(R_wb, f_b) if self._force_aligned else R_wb
                k = self._row(len(self._t) - 1)
                self._cw.seed_step(
                    self._P_buf, self._P is not None, B, dt_s, self._step_q(dt_s), self._blk, self._qw, k,
                    self._m, self._W, self._M,
                )  # fmt: skip
            return
        w0, w1, w2 = imu.omega_b.tolist()
        if self._b_g is not None:
            b_g = xs[self._b_g]
            w0, w1, w2 = w0 - b_g[0], w1 - b_g[1], w2 - b_g[2]
        if self._family == "ins":  # the step below and its F, Q, compiled (covariance_window.ins_step)
            k = self._row(len(self._t))
            self._t.append(imu.t_ns)
            self._s.append(
                self._cw.ins_step(
                    self._P_buf, self._P is not None, s, self._dq, (w0, w1, w2), f_bar, dt_s,
                    self._step_q(dt_s), self._blk, self._qw, k, self._W, self._M,
                )
            )  # fmt: skip
            return
        q = (s[6], s[7], s[8], s[9])
        dq_phi = quat_exp_floats((w0 * dt_s, w1 * dt_s, w2 * dt_s))
        q_new = quat_normalize_floats(quat_multiply_floats(q, dq_phi))  # q ⊗ Exp((ω − b_g) dt)
        self._append(imu.t_ns, s, quat_to_rotmat_floats(q_new), f_bar, dt_s, q_new)  # f in the end's frame

    def _append(
        self, t_ns: int, s: tuple[float, ...], R_raw: Mat3f, f_bar: Vec3f, dt_s: float, q: tuple[float, ...]
    ) -> None:
        """The raw state after ``s`` over a step of ``dt_s`` with ``R f̄`` held, attitude ``q`` after it."""
        self._t.append(t_ns)
        self._s.append(raw_step(s, R_raw, f_bar, dt_s) + q)

    def advance(self, *, updated: bool = False) -> bool:
        """Follow the delayed filter, which has just stepped to its ``t_ns``: drop what it has passed.

        Args:
            updated: Whether its covariance changed by more than its model's prediction since the
                last call (an update, a split step, a widening): the online covariance takes the
                change carried over the window.

        Returns:
            Whether a predictor state at the filter's time is kept (what :meth:`correct` corrects).
        """
        t_d = self.filt.t_ns
        head, last = self._head, len(self._t) - 1
        while head < last and self._t[head] < t_d:
            head += 1
        if self._family is not None:
            self._follow_covariance(self._head, head, updated)
        if head > _COMPACT:  # drop what the head has passed, now and then
            self._drop_rows(head)
            del self._t[:head]
            del self._s[:head]
            head = 0
        self._head = head
        if t_d - self._t_ref_ns > _REBASE_NS:
            self._rebase()
        return self._t[self._head] == t_d

    def correct(self, gain_p: float, gain_v: float, gain_att: float) -> None:
        """Pull the predictor toward the delayed filter, which has just stepped to its ``t_ns``
        (after :meth:`advance`).

        Args:
            gain_p: Fraction of the position error corrected, in (0, 1].
            gain_v: Fraction of the velocity error corrected, in (0, 1].
            gain_att: Fraction of the attitude error corrected, in (0, 1].
        """
        t_d = self._t[self._head]
        if t_d != self.filt.t_ns:  # call after advance(): no state at the filter's time
            return
        (p0, p1, p2), (v0, v1, v2), q_o = self._corrected(t_d, self._s[self._head])
        (pf0, pf1, pf2), (vf0, vf1, vf2), q_f = self._filter_pvq()
        tau = (t_d - self._t_ref_ns) * 1e-9
        h = 0.5 * tau * tau
        gx, gy, gz = self._g
        u_o = (v0 - gx * tau, v1 - gy * tau, v2 - gz * tau)
        r_o = (p0 - gx * h, p1 - gy * h, p2 - gz * h)
        u_t = (u_o[0] + gain_v * (vf0 - v0), u_o[1] + gain_v * (vf1 - v1), u_o[2] + gain_v * (vf2 - v2))
        r_t = (r_o[0] + gain_p * (pf0 - p0), r_o[1] + gain_p * (pf1 - p1), r_o[2] + gain_p * (pf2 - p2))
        R_c = _IDENTITY
        if q_o is not None and q_f is not None:
            q_o_inv = (-q_o[0], -q_o[1], -q_o[2], q_o[3])
            t0, t1, t2 = quat_log_floats(quat_multiply_floats(q_f, q_o_inv))
            dq_c = quat_exp_floats((gain_att * t0, gain_att * t1, gain_att * t2))  # q* = Exp(g δθ_w) ⊗ q_o
            R_c = quat_to_rotmat_floats(dq_c)
            self._dq = quat_normalize_floats(quat_multiply_floats(dq_c, self._dq))  # G ← C ∘ G
            self._dR = mat3_multiply_floats(R_c, self._dR)
        # the map C sends the corrected state at t_d to the target:
        # c_u = u* − R_c u_o,  c_r = r* − R_c r_o − c_u τ
        Ru, Rr = _mat_vec(R_c, u_o), _mat_vec(R_c, r_o)
        c_u = (u_t[0] - Ru[0], u_t[1] - Ru[1], u_t[2] - Ru[2])
        c_r = (r_t[0] - Rr[0] - c_u[0] * tau, r_t[1] - Rr[1] - c_u[1] * tau, r_t[2] - Rr[2] - c_u[2] * tau)
        Gu, Gr = _mat_vec(R_c, self._c_u), _mat_vec(R_c, self._c_r)
        self._c_u = (Gu[0] + c_u[0], Gu[1] + c_u[1], Gu[2] + c_u[2])
        self._c_r = (Gr[0] + c_r[0], Gr[1] + c_r[1], Gr[2] + c_r[2])

    # ------------------------------------------------------------------ internals

    def _rebase(self) -> None:
        """Re-anchor: raw := G(raw) with ``t_ref`` at the oldest state, ``G`` := identity."""
        head = self._head
        states = [self._corrected(t, s) for t, s in zip(self._t[head:], self._s[head:], strict=True)]
        self._drop_rows(head)
        self._t = self._t[head:]
        self._t_ref_ns = self._t[0]
        self._dq, self._dR, self._c_u, self._c_r = _UNIT, _IDENTITY, _ZERO, _ZERO
        self._s = [self._to_raw(t, *pvq) for t, pvq in zip(self._t, states, strict=True)]
        self._head = 0

    def _step_q(self, dt_s: float) -> FloatArray:
        """The model's ``Q`` over a step of ``dt_s``, cached per step length; never write it."""
        Q = self._steps.get(dt_s)
        if Q is not None:
            return Q
        assert self._tuning is not None  # only called when the family is known
        proc = self._tuning.process
        if self._family == "ins":
            Q = ins_Q(dt_s, proc)
        else:
            Q = seed_Q(self._m, dt_s, proc, bias=self._seed_bias, lever=self._seed_lever)
        if len(self._steps) > _CACHE:
            self._steps.clear()
        self._steps[dt_s] = Q
        return Q

    def _row(self, k: int) -> int:
        """Row ``k`` of the window's step arrays, for the raw state ``self._t[k]`` (grown to hold it)."""
        if k >= len(self._blk):
            grow = len(self._blk)
            self._blk = np.concatenate([self._blk, np.zeros((grow, self._blk.shape[1]))])
            self._qw = np.concatenate([self._qw, np.zeros((grow, self._m, self._m))])
        return k

    def _drop_rows(self, head: int) -> None:
        """Shift the step rows with the lists when the states before ``head`` are dropped."""
        if self._family is None:  # no rows are written for a filter of no built-in family
            return
        n = len(self._t)
        self._blk[: n - head] = self._blk[head:n]
        self._qw[: n - head] = self._qw[head:n]

    def _anchor_steps(self, head: int) -> int:
        """Steps of the delayed filter after which the online covariance is propagated afresh."""
        if self._family == "seed":
            return _ANCHOR_STEPS
        return max(min(2 * (len(self._t) - head - 1), _INS_ANCHOR_STEPS), 1)

    def _anchor(self, P_d: FloatArray, head: int) -> None:
        """The online covariance afresh: ``P_d`` propagated through every step after ``head``."""
        ins = self._family == "ins"
        P_d = np.ascontiguousarray(P_d)
        self._cw.anchor(self._P_buf, P_d, self._blk, self._qw, head + 1, len(self._t), ins, self._W, self._M)
        self._P = self._P_buf
        self._since_anchor = 0

    def _follow_covariance(self, old_head: int, head: int, updated: bool) -> None:
        """The online covariance after the delayed filter passed the steps ``old_head+1 … head``.

        The online covariance is ``Φ P_d Φᵀ + Q_w`` over the window.  When the filter only
        predicted over the steps it passed, that is unchanged (up to the filter's linearisation
        at its own states); otherwise the change ``D = P_d − T(P_d,old)`` (``T`` the passed steps'
        maps) is carried over the rest of the window, ``P += Φ D Φᵀ``.  Now and then
        it is propagated afresh (:meth:`_anchor_steps`), so what the filter's own linearisation
        differs by never builds up.
        """
        P_d = self._view()[2]
        self._since_anchor += 1
        if self._t[head] != self.filt.t_ns:  # no state at the filter's time: start afresh when asked
            self._P = None
        elif self._P is None or self._since_anchor >= self._anchor_steps(head):
            self._anchor(P_d, head)
        elif updated and self._P_d is not None:
            self._cw.follow(
                self._P_buf, np.ascontiguousarray(P_d), self._P_d, self._blk, self._qw, old_head + 1,
                head + 1, len(self._t), self._family == "ins", self._T, self._D, self._W, self._M,
            )  # fmt: skip
        self._P_d = P_d.copy()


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
