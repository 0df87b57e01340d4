"""Many tunings of the seed ``ekf`` over one log in one compiled pass (the tuning axis innermost).

State space per tuning: ``x = [p_wb(3), v_wb(3), b_a(3)]``, as :mod:`estwork.fast.ekf`.
The ``N`` tunings differ only in their noise (process densities or step variances,
random walks, pose noise), so every decision that depends on time alone (the event
order, ``drop``'s tolerance, the attitude input ``R_wb``, the transition matrix F) is
shared, and the state lives in arrays shaped ``x (9, N)`` and ``P (9, 9, N)``: the
innermost loop of every block product runs over the tunings, contiguous in memory,
which LLVM vectorises (no branches in it; accepted and gated updates are selected,
not branched).

The equations and their order are those of :func:`estwork.fast.ekf.ekf_predict` and
:func:`estwork.fast.ekf.ekf_update`; the one difference is S⁻¹, taken from the
Cholesky factor that the NIS needs anyway instead of by Gauss-Jordan (they agree to
rounding).  A tuning whose S stops being positive definite, or whose state or
covariance stops being finite, is marked with its status and left to the
single-tuning path (its numbers here are not used).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from estwork.fast.layout import (
    C_APPLIED,
    C_DROPPED,
    C_FAIL_INDEX,
    C_FAIL_T_NS,
    C_GATED,
    C_READMITTED,
    C_REJECTED,
    C_ROWS,
    C_STATUS,
    C_STEPS,
    C_TOO_LATE,
    FP_BA_D2,
    FP_BA_STEP,
    FP_GATE_GAP_S,
    FP_GATE_THR3,
    FP_GRAVITY,
    FP_KIN_STEP,
    FP_P_BS,
    FP_Q_PP,
    FP_Q_VV,
    FP_S2_ACC,
    IP_FIRST,
    IP_GATE_MAX_REJECTIONS,
    IP_GATE_ON,
    IP_STRATEGY,
    IP_TOLERANCE_NS,
    STATUS_COV_NEGATIVE,
    STATUS_COV_NOT_FINITE,
    STATUS_OK,
    STATUS_SINGULAR,
    STATUS_STATE_NOT_FINITE,
    STRATEGY_DROP,
)
from estwork.fast.linalg import rotmat_into
from estwork.typing import BoolArray, FloatArray, IntArray

__all__ = ["LOG_2PI", "run_batch_events"]

LOG_2PI = math.log(2.0 * math.pi)
"""``log 2π``, the constant term of a Gaussian log-likelihood per residual dimension."""

ImuArrays = tuple[IntArray, FloatArray, FloatArray]  # t_ns (N,), f_b (N, 3), q_wb (N, 4)
MeasArrays = tuple[IntArray, FloatArray, FloatArray, BoolArray]  # t_ns, p_ws (M, 3), var (M, 6), var ok (M,)
Noise = tuple[FloatArray, FloatArray, BoolArray]  # fpn (N_FP, N), r_default (6, N), use message var (N,)
Outputs = tuple[FloatArray, FloatArray, BoolArray, FloatArray]  # x (N, n, 9), var (N, n, 9), done (n,), pv
Work = tuple[FloatArray, FloatArray, FloatArray, BoolArray]  # K (9, 3, N), A (9, 9, N), V (24, N), gate (N,)
Rows = tuple[IntArray, FloatArray, FloatArray, FloatArray, FloatArray, BoolArray]
# meas index (M,); per tuning: nu (N, M, 6), var_nu (N, M, 6), logdet (N, M), nis (N, M), accepted (N, M)


@njit(cache=True, error_model="numpy")
def _predict(
    x: FloatArray,
    P: FloatArray,
    R: FloatArray,
    q_wb: FloatArray,
    f_b: FloatArray,
    dt: float,
    fp: FloatArray,
    fpn: FloatArray,
    T: FloatArray,
) -> None:
    """``ekf_predict`` of every tuning over ``dt`` [s]: ``x (9, N)``, ``P (9, 9, N)``, T scratch like P."""
    rotmat_into(q_wb, R)
    if dt == 0.0:
        return  # a sample at the current time only refreshes the attitude input
    n_tun = x.shape[1]
    half = 0.5 * dt * dt
    g = fp[FP_GRAVITY]
    f0, f1, f2 = f_b[0], f_b[1], f_b[2]
    r00, r01, r02 = R[0, 0], R[0, 1], R[0, 2]
    r10, r11, r12 = R[1, 0], R[1, 1], R[1, 2]
    r20, r21, r22 = R[2, 0], R[2, 1], R[2, 2]
    for n in range(n_tun):
        a0, a1, a2 = f0 - x[6, n], f1 - x[7, n], f2 - x[8, n]
        aw0 = r00 * a0 + r01 * a1 + r02 * a2
        aw1 = r10 * a0 + r11 * a1 + r12 * a2
        aw2 = r20 * a0 + r21 * a1 + r22 * a2 - g
        # p' = p + T v + ½T² (R (f − b_a) + g);  v' = v + T (R (f − b_a) + g)
        x[0, n] = x[0, n] + dt * x[3, n] + half * aw0
        x[1, n] = x[1, n] + dt * x[4, n] + half * aw1
        x[2, n] = x[2, n] + dt * x[5, n] + half * aw2
        x[3, n] = x[3, n] + dt * aw0
        x[4, n] = x[4, n] + dt * aw1
        x[5, n] = x[5, n] + dt * aw2
    # P = F P Fᵀ + Q, with C = −½T² R and D = −T R the only non-trivial blocks
    for c in range(9):
        for r in range(3):
            ra, rb, rc = R[r, 0], R[r, 1], R[r, 2]
            for n in range(n_tun):
                cb = ra * P[6, c, n] + rb * P[7, c, n] + rc * P[8, c, n]
                T[r, c, n] = P[r, c, n] + dt * P[3 + r, c, n] - half * cb
                T[3 + r, c, n] = P[3 + r, c, n] - dt * cb
                T[6 + r, c, n] = P[6 + r, c, n]
    for r in range(9):
        for a in range(3):
            ra, rb, rc = R[a, 0], R[a, 1], R[a, 2]
            for n in range(n_tun):
                tb = T[r, 6, n] * ra + T[r, 7, n] * rb + T[r, 8, n] * rc
                P[r, a, n] = T[r, a, n] + dt * T[r, 3 + a, n] - half * tb
                P[r, 3 + a, n] = T[r, 3 + a, n] - dt * tb
                P[r, 6 + a, n] = T[r, 6 + a, n]
    dt2, dt3 = dt**2, dt**3
    for n in range(n_tun):
        # kinematic_Q: per-step variances, else the white-acceleration density
        s2 = fpn[FP_S2_ACC, n]
        step = fpn[FP_KIN_STEP, n] != 0.0
        q_pp = fpn[FP_Q_PP, n] if step else s2 * dt3 / 3
        q_pv = 0.0 if step else s2 * dt2 / 2
        q_vv = fpn[FP_Q_VV, n] if step else s2 * dt
        b_step = fpn[FP_BA_STEP, n]
        q_bb = fpn[FP_BA_D2, n] * dt if math.isnan(b_step) else b_step
        for a in range(3):
            P[a, a, n] += q_pp
            P[a, 3 + a, n] += q_pv
            P[3 + a, a, n] += q_pv
            P[3 + a, 3 + a, n] += q_vv
            P[6 + a, 6 + a, n] += q_bb


@njit(cache=True, error_model="numpy")
def _update(
    j: int,
    x: FloatArray,
    P: FloatArray,
    R: FloatArray,
    meas: MeasArrays,
    noise: Noise,
    use_gate: BoolArray,
    threshold: float,
    fp: FloatArray,
    work: Work,
) -> None:
    """``ekf_update`` of every tuning with measurement ``j`` (gate decided per tuning).

    Writes into ``work``'s vectors (``V``, (24, N)): ν in rows 0-2, diag S in 6-8, the NIS in 12,
    log det S in 13, accepted (1.0/0.0) in 14, and 1.0 in 15 where S is not positive definite.
    """
    _, p_ws, var_msg, var_ok = meas
    _, r_default, use_msg = noise
    K, A, V, _ = work
    n_tun = x.shape[1]
    own = var_ok[j]
    z0, z1, z2 = p_ws[j, 0], p_ws[j, 1], p_ws[j, 2]
    pb0, pb1, pb2 = fp[FP_P_BS], fp[FP_P_BS + 1], fp[FP_P_BS + 2]
    for n in range(n_tun):
        msg = own and use_msg[n]
        rv0 = var_msg[j, 0] if msg else r_default[0, n]
        rv1 = var_msg[j, 1] if msg else r_default[1, n]
        rv2 = var_msg[j, 2] if msg else r_default[2, n]
        V[16, n], V[17, n], V[18, n] = rv0, rv1, rv2
        nu0 = z0 - (x[0, n] + R[0, 0] * pb0 + R[0, 1] * pb1 + R[0, 2] * pb2)
        nu1 = z1 - (x[1, n] + R[1, 0] * pb0 + R[1, 1] * pb1 + R[1, 2] * pb2)
        nu2 = z2 - (x[2, n] + R[2, 0] * pb0 + R[2, 1] * pb1 + R[2, 2] * pb2)
        # S = H P Hᵀ + R and its Cholesky factor L (nis_cholesky's order)
        s00, s10, s20 = P[0, 0, n] + rv0, P[1, 0, n], P[2, 0, n]
        s11, s21, s22 = P[1, 1, n] + rv1, P[2, 1, n], P[2, 2, n] + rv2
        bad = not s00 > 0.0
        l00 = math.sqrt(s00)
        l10 = s10 / l00
        l20 = s20 / l00
        d11 = s11 - l10 * l10
        bad = bad or not d11 > 0.0
        l11 = math.sqrt(d11)
        l21 = (s21 - l20 * l10) / l11
        d22 = s22 - l20 * l20 - l21 * l21
        bad = bad or not d22 > 0.0
        l22 = math.sqrt(d22)
        w0 = nu0 / l00
        w1 = (nu1 - l10 * w0) / l11
        w2 = (nu2 - l20 * w0 - l21 * w1) / l22
        nis = w0 * w0 + w1 * w1 + w2 * w2
        logdet = 2.0 * (math.log(l00) + math.log(l11) + math.log(l22))
        accepted = not (use_gate[n] and nis > threshold)
        # S⁻¹ = L⁻ᵀ L⁻¹
        i00, i11, i22 = 1.0 / l00, 1.0 / l11, 1.0 / l22
        i10 = -l10 * i00 * i11
        i21 = -l21 * i11 * i22
        i20 = -(l20 * i00 + l21 * i10) * i22
        V[0, n], V[1, n], V[2, n] = nu0, nu1, nu2
        V[6, n], V[7, n], V[8, n] = s00, s11, s22
        V[12, n] = math.inf if bad else nis
        V[13, n] = math.nan if bad else logdet
        V[14, n] = 1.0 if accepted and not bad else 0.0
        V[15, n] = 1.0 if bad else 0.0
        V[3, n] = i00 * i00 + i10 * i10 + i20 * i20  # SI00
        V[4, n] = i10 * i11 + i20 * i21  # SI01
        V[5, n] = i20 * i22  # SI02
        V[9, n] = i11 * i11 + i21 * i21  # SI11
        V[10, n] = i21 * i22  # SI12
        V[11, n] = i22 * i22  # SI22
    # K = P Hᵀ S⁻¹ = P[:, :3] S⁻¹ (9, 3, N); x = x + K ν where accepted
    for r in range(9):
        for n in range(n_tun):
            p0, p1, p2 = P[r, 0, n], P[r, 1, n], P[r, 2, n]
            k0 = p0 * V[3, n] + p1 * V[4, n] + p2 * V[5, n]
            k1 = p0 * V[4, n] + p1 * V[9, n] + p2 * V[10, n]
            k2 = p0 * V[5, n] + p1 * V[10, n] + p2 * V[11, n]
            K[r, 0, n], K[r, 1, n], K[r, 2, n] = k0, k1, k2
            dx = k0 * V[0, n] + k1 * V[1, n] + k2 * V[2, n]
            x[r, n] = x[r, n] + dx if V[14, n] != 0.0 else x[r, n]
    # P = (I − K H) P (I − K H)ᵀ + K R Kᵀ; A = (I − K H) P = P − K P[:3, :]
    for r in range(9):
        for c in range(9):
            for n in range(n_tun):
                kp = K[r, 0, n] * P[0, c, n] + K[r, 1, n] * P[1, c, n] + K[r, 2, n] * P[2, c, n]
                A[r, c, n] = P[r, c, n] - kp
    for r in range(9):
        for c in range(9):
            for n in range(n_tun):
                ahk = A[r, 0, n] * K[c, 0, n] + A[r, 1, n] * K[c, 1, n] + A[r, 2, n] * K[c, 2, n]
                krk = (
                    K[r, 0, n] * V[16, n] * K[c, 0, n]
                    + K[r, 1, n] * V[17, n] * K[c, 1, n]
                    + K[r, 2, n] * V[18, n] * K[c, 2, n]
                )
                P[r, c, n] = A[r, c, n] - ahk + krk if V[14, n] != 0.0 else P[r, c, n]


@njit(cache=True, error_model="numpy")
def _apply(
    j: int,
    x: FloatArray,
    P: FloatArray,
    R: FloatArray,
    gate_st: IntArray,
    ip: IntArray,
    fp: FloatArray,
    meas: MeasArrays,
    noise: Noise,
    work: Work,
    counts_n: IntArray,
    t_now: int,
) -> None:
    """``Strategy._apply`` per tuning: the gate (its own state per tuning), the update, the counts."""
    t_meas, p_ws = meas[0], meas[1]
    _, _, V, use_gate = work
    n_tun = x.shape[1]
    for n in range(n_tun):
        use_gate[n] = False
    if ip[IP_GATE_ON] != 0:
        pb0, pb1, pb2 = fp[FP_P_BS], fp[FP_P_BS + 1], fp[FP_P_BS + 2]
        for n in range(n_tun):
            run, has_last, last_ns = gate_st[0, n], gate_st[1, n], gate_st[2, n]
            stale = has_last != 0 and (t_meas[j] - last_ns) * 1e-9 > fp[FP_GATE_GAP_S]
            if run >= ip[IP_GATE_MAX_REJECTIONS] or (stale and run > 0):
                counts_n[C_READMITTED, n] += 1
                gate_st[0, n] = 0
                # widen_covariance: P_pp, P_vv += ν² (state unchanged)
                for a in range(3):
                    h = x[a, n] + R[a, 0] * pb0 + R[a, 1] * pb1 + R[a, 2] * pb2
                    d = p_ws[j, a] - h
                    P[a, a, n] += d * d
                    P[3 + a, 3 + a, n] += d * d
            else:
                use_gate[n] = True
    _update(j, x, P, R, meas, noise, use_gate, fp[FP_GATE_THR3], fp, work)
    for n in range(n_tun):
        if V[15, n] != 0.0 and counts_n[C_STATUS, n] == STATUS_OK:
            counts_n[C_STATUS, n] = STATUS_SINGULAR
            counts_n[C_FAIL_T_NS, n] = t_now
            counts_n[C_FAIL_INDEX, n] = -1
        if V[14, n] != 0.0:
            gate_st[0, n] = 0
            gate_st[2, n] = t_meas[j]
            gate_st[1, n] = 1
            counts_n[C_APPLIED, n] += 1
        else:
            gate_st[0, n] += 1
            counts_n[C_REJECTED, n] += 1
            if gate_st[1, n] == 0:
                gate_st[2, n] = t_meas[j]
                gate_st[1, n] = 1
            counts_n[C_GATED, n] += 1


@njit(cache=True, error_model="numpy")
def _check(x: FloatArray, P: FloatArray, k: int, t_ns: int, sums: FloatArray, counts_n: IntArray) -> None:
    """The engine's per-step checks per tuning; the first failure of each tuning is kept."""
    n_tun = x.shape[1]
    for n in range(n_tun):
        sums[0, n] = 0.0
        sums[1, n] = 0.0
        sums[2, n] = 0.0
    for i in range(x.shape[0]):
        for n in range(n_tun):
            sums[0, n] += x[i, n]
    for i in range(P.shape[0]):
        for c in range(P.shape[1]):
            for n in range(n_tun):
                sums[1, n] += P[i, c, n]
        for n in range(n_tun):
            sums[2, n] = max(sums[2, n], abs(P[i, i, n]))
    for n in range(n_tun):
        if counts_n[C_STATUS, n] != STATUS_OK:
            continue
        status = STATUS_OK
        if not math.isfinite(sums[0, n]):  # a sum is finite only when every term is
            status = STATUS_STATE_NOT_FINITE
        elif not math.isfinite(sums[1, n]):
            status = STATUS_COV_NOT_FINITE
        else:
            bound = -1e-12 * max(1.0, sums[2, n])
            for i in range(P.shape[0]):
                if P[i, i, n] < bound:
                    status = STATUS_COV_NEGATIVE
        if status != STATUS_OK:
            counts_n[C_STATUS, n] = status
            counts_n[C_FAIL_INDEX, n] = k
            counts_n[C_FAIL_T_NS, n] = t_ns


@njit(cache=True)
def _record(k: int, x: FloatArray, P: FloatArray, out: Outputs) -> None:
    """Row ``k`` of every tuning's online estimate (and position/velocity covariance, when kept)."""
    out_x, out_var, out_done, out_pv = out
    out_done[k] = True
    if out_x.shape[0] == 0:
        return
    for n in range(x.shape[1]):
        for i in range(9):
            out_x[n, k, i] = x[i, n]
            out_var[n, k, i] = P[i, i, n]
    if out_pv.shape[0] > 0:
        for n in range(x.shape[1]):
            for a in range(6):
                for b in range(6):
                    out_pv[n, k, a, b] = P[a, b, n]


@njit(cache=True)
def _row(j: int, V: FloatArray, rows: Rows, loglik: FloatArray, counts: IntArray) -> None:
    """One innovation row per tuning and the log-likelihood term of every accepted one."""
    row_meas, row_nu, row_var, row_logdet, row_nis, row_acc = rows
    r = counts[C_ROWS]
    row_meas[r] = j
    keep = row_nu.shape[0] > 0
    for n in range(V.shape[1]):
        if V[14, n] != 0.0:
            loglik[n] += 3.0 * LOG_2PI + V[13, n] + V[12, n]
        if keep:
            for a in range(3):
                row_nu[n, r, a] = V[a, n]
                row_var[n, r, a] = V[6 + a, n]
            row_logdet[n, r] = V[13, n]
            row_nis[n, r] = V[12, n]
            row_acc[n, r] = V[14, n] != 0.0
    counts[C_ROWS] = r + 1


@njit(cache=True, error_model="numpy")
def run_batch_events(
    ip: IntArray,
    fp: FloatArray,
    noise: Noise,
    imu: ImuArrays,
    meas: MeasArrays,
    events: tuple[IntArray, IntArray],
    init: tuple[FloatArray, FloatArray],
    out: Outputs,
    rows: Rows,
    loglik: FloatArray,
    counts: IntArray,
    counts_n: IntArray,
) -> None:
    """Replay one log through the ``ekf`` with ``naive`` or ``drop`` for N tunings at once.

    Args:
        ip: Integer parameters (:mod:`estwork.fast.layout`), shape (N_IP,): strategy, tolerance, gate, first.
        fp: Shared float parameters, shape (N_FP,): gravity, lever arm, gate.
        noise: ``(fpn (N_FP, N), r_default (6, N), use_message_var (N,) bool)``: each tuning's
            process parameters (the noise rows of the ``fp`` layout), pose variances [m², rad²]
            and whether it takes a message's own variances.
        imu: ``(t_ns (n,) int64, f_b (n, 3) [m/s²], q_wb (n, 4))``.
        meas: ``(t_ns (M,) int64, p_ws (M, 3) [m], var (M, 6) [m²], var_ok (M,) bool)``: the
            message variances and whether they are usable.
        events: ``(kind (E,), index (E,))`` int64 in arrival order; kind 0 IMU, 1 measurement.
        init: ``(x0 (9, N), P0 (9, 9, N))``.
        out: ``(x (N, n, 9) or (0, n, 9), var like x, done (n,) bool, pv (N, n, 6, 6) or (0, …))``.
        rows: ``(meas_index (M,), nu (N, M, 6) or (0, M, 6), var_nu like nu, logdet (N, M), nis (N, M),
            accepted (N, M) bool)``; only ``meas_index`` is written when the per-tuning arrays are empty.
        loglik: Out: ``Σ (dim log 2π + log det S + NIS)`` over each tuning's accepted updates, (N,).
        counts: Shared counts (steps, dropped, too late, rows), shape (N_COUNTS,), zeros on entry.
        counts_n: Per-tuning counts and status (applied, gated, rejected, readmitted, status, fail
            index, fail t_ns), shape (N_COUNTS, N), zeros on entry.
    """
    strategy = ip[IP_STRATEGY]
    first = ip[IP_FIRST]
    t_imu, f_b, q_wb = imu
    t_meas = meas[0]
    ev_kind, ev_index = events
    x = init[0].copy()
    P = init[1].copy()
    n_tun = x.shape[1]
    R = np.eye(3)
    T = np.zeros((9, 9, n_tun))
    work = (
        np.zeros((9, 3, n_tun)),
        np.zeros((9, 9, n_tun)),
        np.zeros((24, n_tun)),
        np.zeros(n_tun, np.bool_),
    )
    sums = np.zeros((3, n_tun))
    gate_st = np.zeros((3, n_tun), np.int64)  # consecutive rejections, has last, last stamp [ns]
    t_now = t_imu[first]
    t0 = t_now
    rotmat_into(q_wb[first], R)  # the sample at t0 gives the attitude input
    _record(first, x, P, out)
    for e in range(ev_kind.shape[0]):
        i = ev_index[e]
        if ev_kind[e] == 0:
            if i <= first:
                continue
            if t_imu[i] > t_now:
                _predict(x, P, R, q_wb[i], f_b[i], (t_imu[i] - t_now) * 1e-9, fp, noise[0], T)
                t_now = t_imu[i]
            counts[C_STEPS] += 1
            _check(x, P, i, t_imu[i], sums, counts_n)
            _record(i, x, P, out)
        elif t_meas[i] < t0:
            counts[C_TOO_LATE] += 1  # stamped before the filter starts
        elif strategy == STRATEGY_DROP and t_now - t_meas[i] > ip[IP_TOLERANCE_NS]:
            counts[C_DROPPED] += 1
        else:  # naive, or drop within its tolerance
            _apply(i, x, P, R, gate_st, ip, fp, meas, noise, work, counts_n, t_now)
            _row(i, work[2], rows, loglik, counts)
