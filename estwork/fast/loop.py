"""The replay event loop and the delay strategies, compiled, for the built-in models.

Mirrors :func:`estwork.replay.engine.replay` with :mod:`estwork.oosm.strategies` and
:class:`estwork.oosm.gate.Gate` step for step: events in arrival order (the caller's
``np.lexsort((stamp, kind, recv))``), IMU events predict and record the online
estimate, measurement events go through ``naive``, ``drop`` or ``reprocess``.

``reprocess`` keeps its history as entries in a slot pool (a snapshot ``t, x, P, R``
per IMU entry; stamp, decision and reset per measurement entry) ordered by an index
array, so a late measurement inserts an index, not a snapshot.  Only the entries that
a late measurement can restore (the last IMU sample at or before some measurement stamp,
and the first) store ``x`` and ``P``; the others store ``R`` and their time, their state and
variances being their delay-compensated outputs (``IP_LIGHT``).  History older than
the horizon is freed at every IMU step (the Python strategy frees it in batches; the
results do not depend on when, since no admissible measurement reaches behind it).
The caller sizes the pool; an overflow stops with ``STATUS_CAPACITY``.

What runs at every IMU step (predict, check, record, the history's snapshot and
bookkeeping) is inlined into :func:`_event_loop` (``forceinline``, ``error_model="numpy"``
so that no division adds a raising exit), takes every array as an argument or a
tuple item indexed in place, never as a local view, and ends with
:func:`estwork.fast.linalg.hold`: numba's reference-count pruning then removes the
atomic increments and decrements that otherwise cost as much as the arithmetic.
Measurements (updates, re-runs) go through ordinary calls.  The loop and every function
it calls allocate nothing and are compiled without reference counting at all
(:func:`estwork.fast.linalg.njit_borrowing`); only :func:`run_events` allocates.

``reprocess`` on the ekf carries a late update through the history instead of
re-running it where that is exact (:func:`_rp_carries`): the model is affine in the
state with ``F`` and ``Q`` independent of it, so every later entry moves by ``F…F δx``
and its covariance by ``−(F…F Y)(F…F Y)ᵀ``, ``Y Yᵀ = K S Kᵀ``.

The sigma-point filters (``ukf``, ``ukf-eskf``) pass their workspace as ``ws``; the
``ekf``/``eskf`` pass None, and :mod:`estwork.fast.models` resolves predict and update
by its type, so neither specialisation compiles (nor loads from the cache) the other's
models.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from estwork.fast.ekf import ekf_carry_correction
from estwork.fast.layout import (
    C_APPLIED,
    C_DROPPED,
    C_FAIL_INDEX,
    C_FAIL_T_NS,
    C_GATED,
    C_READMITTED,
    C_REJECTED,
    C_REPROCESSED,
    C_ROWS,
    C_STATUS,
    C_STEPS,
    C_TOO_LATE,
    FP_GATE_GAP_S,
    FP_GATE_THR3,
    FP_GATE_THR6,
    FP_P_BS,
    IP_CARRY,
    IP_FIRST,
    IP_GATE_MAX_REJECTIONS,
    IP_GATE_ON,
    IP_HORIZON_NS,
    IP_LIGHT,
    IP_MODEL,
    IP_POSE_ORIENTATION,
    IP_STRATEGY,
    IP_TOLERANCE_NS,
    MODEL_EKF,
    MODEL_ESKF,
    MODEL_UKF,
    MODEL_UKF_ESKF,
    STATUS_CAPACITY,
    STATUS_COV_NEGATIVE,
    STATUS_COV_NOT_FINITE,
    STATUS_LIGHT,
    STATUS_OK,
    STATUS_STATE_NOT_FINITE,
    STRATEGY_DROP,
    STRATEGY_NAIVE,
    STRATEGY_REPROCESS,
)
from estwork.fast.linalg import (
    cut_start,
    hold,
    lu_quadratic,
    nis_cholesky,
    njit_borrowing,
    njit_owning,
    rotmat_at_into,
    rotmat_into,
    slerp_rotmat_into,
)
from estwork.fast.models import model_predict, model_update
from estwork.fast.sigma import V3, PackedWorkspace, unpack
from estwork.typing import BoolArray, FloatArray, FloatColumns, IntArray

__all__ = ["run_events"]

ImuArrays = tuple[IntArray, FloatColumns, FloatColumns, FloatColumns]  # t_ns, omega_b, f_b, q_wb (columns)
MeasArrays = tuple[IntArray, IntArray, FloatArray, FloatArray, FloatArray]  # t_ns, t_recv_ns, p_ws, q_ws, R
Scratch = tuple[FloatArray, FloatArray, FloatArray, FloatArray]  # W, M, V, nu
Rows = tuple[IntArray, FloatArray, FloatArray, FloatArray, FloatArray, BoolArray]
# meas index, nu, diag S, log det S, nis, accepted
History = tuple[IntArray, FloatArray, IntArray, IntArray, IntArray, BoolArray]
# meta, snap, free, order, pending, kept (per IMU sample: whether its entry keeps x and P)
Filtered = tuple[FloatArray, FloatArray, BoolArray, FloatArray]  # x, var, done, pv_cov (N, 6, 6) or (0, 6, 6)
Outputs = tuple[FloatArray, FloatArray, FloatArray, BoolArray, FloatArray]  # x, var, nees, done, pv_cov
Truth = tuple[FloatArray, FloatArray, BoolArray]  # p_wb, v_wb, has truth

# loop state ``st`` (int64)
_T = 0  # filter time [ns]
_RUN = 1  # gate: consecutive rejections
_HAS_LAST = 2  # gate: an update has been seen
_LAST_NS = 3  # gate: stamp of the last accepted (or first) update [ns]
_NFREE = 5  # reprocess: free slots
_O0 = 6  # reprocess: live entries are order[_O0:_O1]
_O1 = 7
_NPEND = 8  # reprocess: measurements waiting for the IMU to pass their stamp
_N_ST = 9

_IMU = 0  # entry kinds
_MEAS = 1


@njit(cache=True, forceinline=True, error_model="numpy")
def _predict(
    model: int,
    x: FloatArray,
    P: FloatArray,
    aux: FloatArray,
    i: int,
    t_to: int,
    st: IntArray,
    imu: ImuArrays,
    fp: FloatArray,
    scr: Scratch,
    ws: PackedWorkspace | None,
    counts: IntArray,
) -> None:
    """Predict to ``t_to`` [ns] with IMU sample ``i`` held over the step.

    ``ws`` is the sigma-point workspace of ``ukf``/``ukf-eskf`` (None for ``ekf``/``eskf``); a
    covariance without a square root sets ``counts[C_STATUS]``.
    """
    t_from = st[_T]
    t_i = imu[0][i]
    split = t_to < t_i  # a step cut at a measurement stamp
    if split and t_to == t_from and model in (MODEL_EKF, MODEL_UKF):
        return  # cut where the filter is: the attitude input stays (SeedEkf.predict)
    dt = (t_to - t_from) * 1e-9
    status = model_predict(model, x, P, aux, i, dt, imu, fp, scr, ws)
    if status != STATUS_OK and counts[C_STATUS] == STATUS_OK:
        counts[C_STATUS] = status
        counts[C_FAIL_T_NS] = st[_T]
    if split and dt > 0.0 and i > 0 and model in (MODEL_EKF, MODEL_UKF):
        # what is measured at the cut sees the attitude input interpolated to it (the force
        # used sample i's): from the sample before to i, the same rotation as from the step's start
        j = cut_start(imu[0], i)
        t_prev = imu[0][j]
        slerp_rotmat_into(imu[3], j, i, (t_to - t_prev) / (t_i - t_prev), aux)
    st[_T] = t_to
    hold(x, P, aux, st, imu, fp, scr, ws, counts)


@njit(cache=True, forceinline=True, error_model="numpy")
def _write_estimate(
    model: int,
    x: FloatArray,
    P: FloatArray,
    out_x: FloatArray,
    out_var: FloatArray,
    k: int,
) -> None:
    """Row ``k`` of the filter's ``estimate()``: state (eskf ``qw ≥ 0``) and variances."""
    flip = (model in (MODEL_ESKF, MODEL_UKF_ESKF)) and x[9] < 0
    for i in range(x.shape[0]):
        out_x[k, i] = -x[i] if flip and 6 <= i < 10 else x[i]
    for i in range(P.shape[0]):
        out_var[k, i] = P[i, i]
    hold(x, P, out_x, out_var)


@njit_borrowing
def _widen(
    model: int,
    x: FloatArray,
    P: FloatArray,
    aux: FloatArray,
    p_ws: FloatArray,
    fp: FloatArray,
    R: FloatArray,
    ws: PackedWorkspace | None,
) -> None:
    """``widen_covariance``: P_pp, P_vv += ν², ν = p_ws − (p_wb + R_wb p_bs) (state unchanged).

    ``R_wb`` is the attitude input ``aux`` (ekf, ukf), or the nominal attitude (eskf, ukf-eskf;
    ``R`` is scratch).  The sigma-point filters form ``R_wb p_bs`` as their ``hx`` does (a BLAS
    product, in their workspace ``ws``): their sums magnify a difference in its rounding.
    """
    if model in (MODEL_ESKF, MODEL_UKF_ESKF):
        rotmat_into(x[6:10], R)
    else:
        R = aux
    if ws is None:
        for a in range(3):
            h = x[a] + R[a, 0] * fp[FP_P_BS] + R[a, 1] * fp[FP_P_BS + 1] + R[a, 2] * fp[FP_P_BS + 2]
            d = p_ws[a] - h
            P[a, a] += d * d
            P[3 + a, 3 + a] += d * d
    else:
        _sigma_lever(R, fp, ws)
        r_p = unpack(ws)[V3][7]
        for a in range(3):
            d = p_ws[a] - (x[a] + r_p[a])
            P[a, a] += d * d
            P[3 + a, 3 + a] += d * d
    hold(x, P, aux, p_ws, fp, R, ws)


@njit_owning
def _sigma_lever(R: FloatArray, fp: FloatArray, ws: PackedWorkspace) -> None:
    """``R_wb p_bs`` as the sigma-point filters' ``hx`` forms it: a BLAS product into ``ws``
    (``unpack(ws)[V3][7]``, shape (3,)).

    Compiled with numba's runtime (BLAS needs it), apart from the loop that calls it; it
    hands nothing back, so the loop holds no reference it would have to release.
    """
    v3 = unpack(ws)[V3]
    p_bs, r_p = v3[6], v3[7]
    for a in range(3):
        p_bs[a] = fp[FP_P_BS + a]
    np.dot(R, p_bs, r_p)


@njit(cache=True, forceinline=True, error_model="numpy")
def _readmits(j: int, st: IntArray, ip: IntArray, fp: FloatArray, t_meas: IntArray) -> bool:
    """Whether the gate re-admits measurement ``j`` (it widens P first) in the gate state ``st``."""
    if ip[IP_GATE_ON] == 0:
        return False
    stale = st[_HAS_LAST] != 0 and (t_meas[j] - st[_LAST_NS]) * 1e-9 > fp[FP_GATE_GAP_S]
    hold(st, ip, fp, t_meas)
    return bool(st[_RUN] >= ip[IP_GATE_MAX_REJECTIONS] or (stale and st[_RUN] > 0))


@njit_borrowing
def _apply(
    model: int,
    j: int,
    record: bool,
    x: FloatArray,
    P: FloatArray,
    aux: FloatArray,
    st: IntArray,
    counts: IntArray,
    ip: IntArray,
    fp: FloatArray,
    meas: MeasArrays,
    scr: Scratch,
    ws: PackedWorkspace | None,
    rows: Rows,
    covariance: bool = True,
) -> int:
    """``Strategy._apply``: the gate, the update, the counts, and (``record``) the innovation row.

    Every update is decided by the gate with the filter and gate state as they are now,
    a re-run one (``record`` False: ``reprocess``) as well; only a new measurement gets
    an innovation row.  Returns whether it was accepted (0/1), -1 when a singular S set
    ``STATUS_SINGULAR``.  ``covariance`` False (ekf, no gate re-admission): the update
    leaves ``P`` as it was (see :func:`estwork.fast.ekf.ekf_update`).
    """
    t_meas, p_ws, q_ws, r_diag = meas[0], meas[2], meas[3], meas[4]
    W, M, V, nu = scr
    if counts[C_STATUS] != STATUS_OK:
        return -1  # a predict before it failed
    full = (model in (MODEL_ESKF, MODEL_UKF_ESKF)) and ip[IP_POSE_ORIENTATION] != 0
    k = 6 if full else 3
    use_gate = False
    threshold = 0.0
    reset = False
    if ip[IP_GATE_ON] != 0:
        if _readmits(j, st, ip, fp, t_meas):
            counts[C_READMITTED] += 1
            st[_RUN] = 0
            reset = True
        else:
            use_gate = True
            threshold = fp[FP_GATE_THR6] if k == 6 else fp[FP_GATE_THR3]
    if reset:
        _widen(model, x, P, aux, p_ws[j], fp, M[7], ws)
    nis, accepted, fail = model_update(
        model, x, P, aux, j, full, use_gate, threshold, fp, meas, scr, ws, covariance
    )
    if fail != STATUS_OK:
        counts[C_STATUS] = fail
        counts[C_FAIL_T_NS] = st[_T]
        return -1
    if accepted:
        st[_RUN] = 0
        st[_LAST_NS] = t_meas[j]
        st[_HAS_LAST] = 1
        counts[C_APPLIED] += 1
    else:
        st[_RUN] += 1
        counts[C_REJECTED] += 1
        if st[_HAS_LAST] == 0:
            st[_LAST_NS] = t_meas[j]
            st[_HAS_LAST] = 1
        counts[C_GATED] += 1
    if record:  # rows: meas index, nu, diag S, log det S, nis, accepted
        r = counts[C_ROWS]
        rows[0][r] = j
        for a in range(k):
            rows[1][r, a] = nu[a]
            rows[2][r, a] = nu[6 + a]
        rows[3][r] = nu[12]
        rows[4][r] = nis
        rows[5][r] = accepted
        counts[C_ROWS] = r + 1
    hold(x, P, aux, st, counts, ip, fp, meas, scr, ws, rows, t_meas, p_ws, q_ws, r_diag, W, M, V, nu)
    return 1 if accepted else 0


@njit(cache=True, forceinline=True, error_model="numpy")
def _check(x: FloatArray, P: FloatArray) -> int:
    """The engine's per-step checks: finite state, finite covariance, no negative variance."""
    n = P.shape[0]
    total = 0.0
    for i in range(x.shape[0]):
        total += x[i]
    if not math.isfinite(total):  # a sum is finite only when every term is
        for i in range(x.shape[0]):
            if not math.isfinite(x[i]):
                return STATUS_STATE_NOT_FINITE
    s0, s1, s2 = 0.0, 0.0, 0.0  # three partial sums: a third of the chain of dependent additions
    dmax = 0.0
    for i in range(n):
        j = 0
        while j + 2 < n:
            s0 += P[i, j]
            s1 += P[i, j + 1]
            s2 += P[i, j + 2]
            j += 3
        while j < n:
            s0 += P[i, j]
            j += 1
        dmax = max(dmax, abs(P[i, i]))
    total = s0 + s1 + s2
    if not math.isfinite(total):
        for i in range(n):
            for j in range(n):
                if not math.isfinite(P[i, j]):
                    return STATUS_COV_NOT_FINITE
    bound = -1e-12 * max(1.0, dmax)
    for i in range(n):
        if P[i, i] < bound:
            return STATUS_COV_NEGATIVE
    hold(x, P)
    return STATUS_OK


@njit(cache=True, forceinline=True, error_model="numpy")
def _record(
    model: int,
    k: int,
    x: FloatArray,
    P: FloatArray,
    truth: Truth,
    out: Outputs,
    scr: Scratch,
) -> None:
    """Record the online estimate of IMU step ``k`` and its position+velocity NEES."""
    truth_p, truth_v, has_truth = truth
    out_x, out_var, out_nees, out_done, out_pv = out
    W, V = scr[0], scr[2]
    _write_estimate(model, x, P, out_x, out_var, k)
    if has_truth[k]:
        for a in range(3):  # the error e in V[7]
            V[7, a] = out_x[k, a] - truth_p[k, a]
            V[7, 3 + a] = out_x[k, 3 + a] - truth_v[k, a]
        out_nees[k] = lu_quadratic(P, V[7], 6, W[0], V[6])
    out_done[k] = True
    if out_pv.shape[0] > 0:
        for a in range(6):
            for b in range(6):
                out_pv[k, a, b] = P[a, b]
    hold(truth_p, truth_v, has_truth, out_x, out_var, out_nees, out_done, out_pv, W, V)
    hold(x, P, truth, out, scr)


# --------------------------------------------------------------------------- reprocess history
# hist = (meta (cap, _N_META) int64, snap (cap, nx + np² + 9 [+ 27 ekf]), free (cap,), order (2 cap + 8,),
# pending (M,)), indexed in place (hist[_META][slot, _M_T]): see :func:`estwork.fast.linalg.hold`.
# An ekf snapshot row is x (9), P (81, row-major), R_wb (9), then Y (9×3, row-major): with
# _M_DOWNDATE set, the entry's covariance is P − Y Yᵀ (a carried correction not yet subtracted).
# kept (N,) bool: an IMU entry whose sample is not kept (``IP_LIGHT``) stores R_wb, its time and
# gate state only; its x and the diagonal of its P are its delay-compensated estimate in ``filt``
# (the ekf's carry moves them there), and it is never restored: only the entry at or before a
# measurement stamp (the base of a re-run or carry) and the initial one are (:func:`_kept_samples`).
_META, _SNAP, _FREE, _ORDER, _PEND, _KEPT = 0, 1, 2, 3, 4, 5
_M_T = 0  # entry stamp [ns]
_M_KIND = 1  # _IMU or _MEAS
_M_REF = 2  # IMU or measurement index
_M_HAS_IMU = 3  # an IMU entry with a sample (0 for the initial entry)
_M_ACC = 4  # measurement entries: the latest decision (0 rejected, 1 accepted)
_M_DOWNDATE = 5  # IMU entries: 1 when the stored P still lacks −Y Yᵀ (ekf; see _rp_carry)
_M_TCUR = 6  # IMU entries: filter time of the snapshot [ns]
_M_GATE = 7  # IMU entries: gate state and decision counts at the snapshot, _N_GATE columns
_GATE_ST = (_RUN, _HAS_LAST, _LAST_NS)  # loop-state entries of the gate
_GATE_COUNTS = (C_APPLIED, C_GATED, C_REJECTED, C_READMITTED)  # counts the gate's decisions make
_N_META = 14


@njit(cache=True, forceinline=True, error_model="numpy")
def _rp_new_slot(
    kind: int,
    t: int,
    ref: int,
    has_imu: int,
    accepted: int,
    st: IntArray,
    hist: History,
    counts: IntArray,
) -> int:
    """A free slot filled with an entry's metadata (no pending downdate), or -1 (``STATUS_CAPACITY``)."""
    if st[_NFREE] == 0:
        counts[C_STATUS] = STATUS_CAPACITY
        return -1
    st[_NFREE] -= 1
    slot = hist[_FREE][st[_NFREE]]
    hist[_META][slot, _M_T] = t
    hist[_META][slot, _M_KIND] = kind
    hist[_META][slot, _M_REF] = ref
    hist[_META][slot, _M_HAS_IMU] = has_imu
    hist[_META][slot, _M_ACC] = accepted
    hist[_META][slot, _M_DOWNDATE] = 0
    hold(st, hist, counts)
    return int(slot)


@njit(cache=True, forceinline=True, error_model="numpy")
def _rp_place(slot: int, pos: int, st: IntArray, hist: History, counts: IntArray) -> int:
    """Insert ``slot`` at order position ``pos``; returns its position (after compaction) or -1."""
    if st[_O1] == hist[_ORDER].shape[0]:
        o0 = st[_O0]
        if o0 == 0:
            counts[C_STATUS] = STATUS_CAPACITY
            return -1
        for k in range(o0, st[_O1]):
            hist[_ORDER][k - o0] = hist[_ORDER][k]
        st[_O1] -= o0
        st[_O0] = 0
        pos -= o0
    for k in range(st[_O1], pos, -1):
        hist[_ORDER][k] = hist[_ORDER][k - 1]
    hist[_ORDER][pos] = slot
    st[_O1] += 1
    hold(st, hist, counts)
    return pos


@njit(cache=True, forceinline=True, error_model="numpy")
def _rp_snapshot(
    model: int,
    slot: int,
    x: FloatArray,
    P: FloatArray,
    aux: FloatArray,
    st: IntArray,
    counts: IntArray,
    hist: History,
    filt: Filtered,
) -> None:
    """Store the filter, the gate state and the decision counts in an IMU entry's slot.

    Also refreshes the entry's delay-compensated estimate.  An entry whose sample is not
    kept (``hist[_KEPT]``) stores the attitude input, the time, the gate state and the counts only.
    """
    nx, n_p = x.shape[0], P.shape[0]
    ref = hist[_META][slot, _M_REF]
    k = nx + n_p * n_p
    if hist[_KEPT][ref]:
        for i in range(nx):
            hist[_SNAP][slot, i] = x[i]
        k = nx
        for i in range(n_p):
            for j in range(n_p):
                hist[_SNAP][slot, k] = P[i, j]
                k += 1
    for i in range(3):
        for j in range(3):
            hist[_SNAP][slot, k] = aux[i, j]
            k += 1
    hist[_META][slot, _M_TCUR] = st[_T]
    hist[_META][slot, _M_DOWNDATE] = 0
    _save_gate(slot, st, counts, hist)
    _write_estimate(model, x, P, filt[0], filt[1], ref)
    filt[2][ref] = True
    f_pv = filt[3]
    if f_pv.shape[0] > 0:
        for i in range(6):
            for j in range(6):
                f_pv[ref, i, j] = P[i, j]
    hold(x, P, aux, st, counts, hist, filt, f_pv)


@njit(cache=True, forceinline=True, error_model="numpy")
def _save_gate(slot: int, st: IntArray, counts: IntArray, hist: History) -> None:
    """Store the gate state and the decision counts in the entry's metadata row."""
    c = _M_GATE
    for s_k in _GATE_ST:
        hist[_META][slot, c] = st[s_k]
        c += 1
    for c_k in _GATE_COUNTS:
        hist[_META][slot, c] = counts[c_k]
        c += 1
    hold(st, counts, hist)


@njit(cache=True, forceinline=True, error_model="numpy")
def _load_gate(slot: int, st: IntArray, counts: IntArray, hist: History) -> None:
    """The gate state and the decision counts back from the entry's metadata row."""
    c = _M_GATE
    for s_k in _GATE_ST:
        st[s_k] = hist[_META][slot, c]
        c += 1
    for c_k in _GATE_COUNTS:
        counts[c_k] = hist[_META][slot, c]
        c += 1
    hold(st, counts, hist)


@njit(cache=True, forceinline=True, error_model="numpy")
def _downdate(P: FloatArray, hist: History, slot: int, o_y: int, cols: int) -> None:
    """``P[:, :cols] −= (Y Yᵀ)[:, :cols]`` with the entry's pending ``Y`` (n, 3) stored at ``o_y``."""
    for i in range(P.shape[0]):
        for j in range(cols):
            yy = 0.0
            for a in range(3):
                yy += hist[_SNAP][slot, o_y + 3 * i + a] * hist[_SNAP][slot, o_y + 3 * j + a]
            P[i, j] -= yy
    hold(P, hist)


@njit(cache=True, forceinline=True, error_model="numpy")
def _restorable(slot: int, st: IntArray, counts: IntArray, hist: History) -> bool:
    """Whether an IMU entry keeps its state; if not, stops with ``STATUS_LIGHT`` (the wrapper
    runs again keeping every entry)."""
    if hist[_KEPT][hist[_META][slot, _M_REF]]:
        return True
    counts[C_STATUS] = STATUS_LIGHT
    counts[C_FAIL_T_NS] = st[_T]
    hold(st, counts, hist)
    return False


@njit(cache=True, forceinline=True, error_model="numpy")
def _rp_restore(
    slot: int,
    x: FloatArray,
    P: FloatArray,
    aux: FloatArray,
    st: IntArray,
    counts: IntArray,
    hist: History,
) -> None:
    """Go back to the snapshot of an IMU entry: filter, gate state and decision counts."""
    nx, n_p = x.shape[0], P.shape[0]
    for i in range(nx):
        x[i] = hist[_SNAP][slot, i]
    k = nx
    for i in range(n_p):
        for j in range(n_p):
            P[i, j] = hist[_SNAP][slot, k]
            k += 1
    _rp_restore_input(slot, k, aux, st, counts, hist)
    if hist[_META][slot, _M_DOWNDATE] != 0:  # P − Y Yᵀ, Y (n_p, 3) after R_wb
        _downdate(P, hist, slot, k + 9, n_p)
    hold(x, P, aux, st, counts, hist)


@njit(cache=True, forceinline=True, error_model="numpy")
def _rp_restore_input(
    slot: int, o_aux: int, aux: FloatArray, st: IntArray, counts: IntArray, hist: History
) -> None:
    """What every IMU entry keeps, back: the attitude input (stored at ``o_aux``), the filter
    time, the gate state and the decision counts."""
    for i in range(3):
        for j in range(3):
            aux[i, j] = hist[_SNAP][slot, o_aux + 3 * i + j]
    st[_T] = hist[_META][slot, _M_TCUR]
    _load_gate(slot, st, counts, hist)
    hold(aux, st, counts, hist)


@njit(cache=True, forceinline=True, error_model="numpy")
def _rp_start(
    model: int,
    first: int,
    x: FloatArray,
    P: FloatArray,
    aux: FloatArray,
    st: IntArray,
    hist: History,
    filt: Filtered,
    counts: IntArray,
) -> None:
    """``Reprocess._start``: the initial state as the first restorable entry."""
    if st[_O1] > st[_O0]:
        return
    slot = _rp_new_slot(_IMU, st[_T], first, 0, -1, st, hist, counts)
    if slot < 0 or _rp_place(slot, st[_O1], st, hist, counts) < 0:
        return
    _rp_snapshot(model, slot, x, P, aux, st, counts, hist, filt)
    hold(x, P, aux, st, hist, filt, counts)


@njit(cache=True, forceinline=True, error_model="numpy")
def _rp_next_imu(start: int, st: IntArray, hist: History) -> int:
    """IMU index of the first entry at or after order position ``start`` that has a sample."""
    for k in range(start, st[_O1]):
        slot = hist[_ORDER][k]
        if hist[_META][slot, _M_KIND] == _IMU and hist[_META][slot, _M_HAS_IMU] != 0:
            return int(hist[_META][slot, _M_REF])
    hold(st, hist)
    return -1


@njit_borrowing
def _rp_rerun(
    model: int,
    a: int,
    b: int,
    x: FloatArray,
    P: FloatArray,
    aux: FloatArray,
    st: IntArray,
    counts: IntArray,
    ip: IntArray,
    fp: FloatArray,
    imu: ImuArrays,
    meas: MeasArrays,
    scr: Scratch,
    ws: PackedWorkspace | None,
    rows: Rows,
    hist: History,
    filt: Filtered,
) -> None:
    """``Reprocess._rerun``: run entries ``order[a:b]`` again, refreshing snapshots."""
    t_imu = imu[0]
    t_meas = meas[0]
    meta, order = hist[0], hist[3]
    for k in range(a, b):
        slot = order[k]
        if meta[slot, _M_KIND] == _IMU:
            i = meta[slot, _M_REF]
            if t_imu[i] > st[_T]:
                _predict(model, x, P, aux, i, t_imu[i], st, imu, fp, scr, ws, counts)
                counts[C_REPROCESSED] += 1
            _rp_snapshot(model, slot, x, P, aux, st, counts, hist, filt)
        else:
            j = meta[slot, _M_REF]
            nxt = _rp_next_imu(k + 1, st, hist)
            if t_meas[j] > st[_T] and nxt >= 0:
                _predict(model, x, P, aux, nxt, t_meas[j], st, imu, fp, scr, ws, counts)
            accepted = _apply(model, j, False, x, P, aux, st, counts, ip, fp, meas, scr, ws, rows)
            meta[slot, _M_ACC] = accepted  # the gate decides again, as stamp order would
            if counts[C_STATUS] != STATUS_OK:
                return
    hold(x, P, aux, st, counts, ip, fp, imu, meas, scr, ws, rows, hist, filt, t_imu, t_meas, meta, order)


@njit_borrowing
def _rp_carry(
    a: int,
    b: int,
    changed: bool,
    st: IntArray,
    counts: IntArray,
    hist: History,
    filt: Filtered,
    scr: Scratch,
) -> None:
    """The ekf's re-run of the IMU entries ``order[a:b]`` after a correction at ``st[_T]``, carried.

    The seed model is affine in the state with ``F`` and ``Q`` independent of it, so the
    steps after a correction ``(δx, P⁺ − P = −Y Yᵀ)`` give what a re-run would give when
    each entry's stored state gets ``F…F δx`` and its covariance ``−(F…F Y)(F…F Y)ᵀ``
    (:func:`estwork.fast.ekf.ekf_carry_correction`; ``δx`` in ``V[5]``, ``Y`` (9, 3) in
    ``W[5]``).  The covariance's downdate is kept as the entry's ``Y`` and subtracted when
    the entry is restored; an entry that already holds one has it subtracted first.
    An entry whose sample is not kept has its ``filt`` row (its state and variances) moved
    by the correction at once.  ``changed`` False (a gated measurement): the entries only
    take the gate state and counts.  Each entry counts as a reprocessed step and refreshes
    its delay-compensated estimate, as in :func:`_rp_rerun`.  The caller moves the live
    filter by the last entry's correction afterwards.
    """
    W, M, V = scr[0], scr[1], scr[2]
    meta, snap, order = hist[_META], hist[_SNAP], hist[_ORDER]
    out_x, out_var, out_pv = filt[0], filt[1], filt[3]
    keep_pv = out_pv.shape[0] > 0
    n = 9
    o_aux = n + n * n
    o_y = o_aux + 9
    t_prev = st[_T]
    for k in range(a, b):
        slot = order[k]
        counts[C_REPROCESSED] += 1
        if changed:
            for i in range(3):
                for j in range(3):
                    M[6, i, j] = snap[slot, o_aux + 3 * i + j]
            t_k = meta[slot, _M_TCUR]
            ekf_carry_correction(V[5], W[5], M[6], (t_k - t_prev) * 1e-9)
            t_prev = t_k
            if meta[slot, _M_DOWNDATE] != 0:  # the entry's earlier correction, subtracted now
                for i in range(n):
                    for j in range(n):
                        yy = 0.0
                        for c in range(3):
                            yy += snap[slot, o_y + 3 * i + c] * snap[slot, o_y + 3 * j + c]
                        snap[slot, n + n * i + j] -= yy
            ref = meta[slot, _M_REF]
            if hist[_KEPT][ref]:
                for i in range(n):
                    snap[slot, i] += V[5, i]
                    out_x[ref, i] = snap[slot, i]
                    yy = 0.0
                    for c in range(3):
                        snap[slot, o_y + 3 * i + c] = W[5, i, c]
                        yy += W[5, i, c] * W[5, i, c]
                    out_var[ref, i] = snap[slot, n + n * i + i] - yy
                if keep_pv:  # its position/velocity covariance block, downdated as well
                    for i in range(6):
                        for j in range(6):
                            out_pv[ref, i, j] = snap[slot, n + n * i + j]
                    _downdate_pv(out_pv, ref, W[5])
                meta[slot, _M_DOWNDATE] = 1
            else:  # its state and variances are its filt row, downdated now
                for i in range(n):
                    out_x[ref, i] += V[5, i]
                    yy = 0.0
                    for c in range(3):
                        yy += W[5, i, c] * W[5, i, c]
                    out_var[ref, i] -= yy
                if keep_pv:
                    _downdate_pv(out_pv, ref, W[5])
        _save_gate(slot, st, counts, hist)
    hold(st, counts, hist, filt, scr, W, M, V, meta, snap, order, out_x, out_var, out_pv)


@njit(cache=True, forceinline=True, error_model="numpy")
def _downdate_pv(out_pv: FloatArray, ref: int, Y: FloatArray) -> None:
    """``out_pv[ref] −= (Y Yᵀ)[:6, :6]``: a compensated state's p/v block after a carried correction."""
    for i in range(6):
        for j in range(6):
            out_pv[ref, i, j] -= Y[i, 0] * Y[j, 0] + Y[i, 1] * Y[j, 1] + Y[i, 2] * Y[j, 2]
    hold(out_pv, Y)


@njit(cache=True, forceinline=True, error_model="numpy")
def _rp_restore_gain(
    slot: int,
    x: FloatArray,
    P: FloatArray,
    aux: FloatArray,
    st: IntArray,
    counts: IntArray,
    hist: History,
) -> None:
    """:func:`_rp_restore` of an ekf entry, of ``P`` only the first three columns (what the gain needs)."""
    n = 9
    o_y = n + n * n + 9
    for i in range(n):
        x[i] = hist[_SNAP][slot, i]
        for a in range(3):
            P[i, a] = hist[_SNAP][slot, n + n * i + a]
    _rp_restore_input(slot, n + n * n, aux, st, counts, hist)
    if hist[_META][slot, _M_DOWNDATE] != 0:
        _downdate(P, hist, slot, o_y, 3)
    hold(x, P, aux, st, counts, hist)


@njit_borrowing
def _rp_carries(
    j: int,
    pos: int,
    st: IntArray,
    counts: IntArray,
    ip: IntArray,
    fp: FloatArray,
    meas: MeasArrays,
    scr: Scratch,
    rows: Rows,
    hist: History,
    filt: Filtered,
    x: FloatArray,
    P: FloatArray,
    aux: FloatArray,
) -> bool:
    """The ekf's late measurement ``j`` at the stamp of the IMU entry ``order[pos − 1]``, carried.

    When every later entry is an IMU entry (their steps stay those stored), the gate does
    not re-admit (that widens P) and S has a Cholesky factor ``L``: the update is made on
    the entry's state and the first columns of its covariance, its correction
    ``(δx, −Y Yᵀ)`` with ``Y = K L`` (``Y Yᵀ = K S Kᵀ``, what the update takes from P) is
    carried through the later entries (:func:`_rp_carry`), and the live filter (the last
    entry) moved by the last entry's correction.  Returns False, having changed nothing
    that a restore does not set, when that does not hold; True when done (or when the
    update or the history stopped the replay).
    """
    W, M, V = scr[0], scr[1], scr[2]
    meta, order = hist[_META], hist[_ORDER]
    if pos >= st[_O1]:
        return False
    for k in range(pos, st[_O1]):
        if meta[order[k], _M_KIND] != _IMU:
            return False
    if not _restorable(order[pos - 1], st, counts, hist):
        return True
    for i in range(9):  # the live filter (the last entry), in V[3] and W[6]: the gain needs x and P[:, :3]
        V[3, i] = x[i]
        for a in range(3):
            W[6, i, a] = P[i, a]
    _rp_restore_gain(order[pos - 1], x, P, aux, st, counts, hist)
    if _readmits(j, st, ip, fp, meas[0]):
        return False
    S, L = M[4], M[5]
    for a in range(3):
        for b in range(3):
            S[a, b] = P[a, b]  # S = H P Hᵀ + R, as the update forms it
        S[a, a] += meas[4][j, a]
    if not math.isfinite(nis_cholesky(scr[3], S, 3, L, V[4])):
        return False
    for i in range(9):
        V[5, i] = x[i]  # the state before the update
    accepted = _apply(MODEL_EKF, j, True, x, P, aux, st, counts, ip, fp, meas, scr, None, rows, False)
    if counts[C_STATUS] != STATUS_OK:
        return True
    if accepted == 1:
        for i in range(9):
            V[5, i] = x[i] - V[5, i]  # δx
            for c in range(3):
                y = 0.0
                for m in range(c, 3):
                    y += W[4, i, m] * L[m, c]  # Y = K L
                W[5, i, c] = y
    slot = _rp_new_slot(_MEAS, meas[0][j], j, 0, accepted, st, hist, counts)
    if slot < 0:
        return True
    pos = _rp_place(slot, pos, st, hist, counts)
    if pos < 0:
        return True
    _rp_carry(pos + 1, st[_O1], accepted == 1, st, counts, hist, filt, scr)
    # the live filter is the last entry: it moves by that entry's (δx, −Y Yᵀ), as a restore would
    _rp_restore_input(order[st[_O1] - 1], 9 + 81, aux, st, counts, hist)
    for i in range(9):
        x[i] = V[3, i]
        for a in range(3):
            P[i, a] = W[6, i, a]
    if accepted == 1:
        for i in range(9):
            x[i] += V[5, i]
            for m in range(9):
                yy = 0.0
                for c in range(3):
                    yy += W[5, i, c] * W[5, m, c]
                P[i, m] -= yy
    hold(st, counts, ip, fp, meas, scr, rows, hist, filt, x, P, aux, W, M, V, meta, order, S, L)
    return True


@njit_borrowing
def _rp_on_imu_pending(
    model: int,
    i: int,
    x: FloatArray,
    P: FloatArray,
    aux: FloatArray,
    st: IntArray,
    counts: IntArray,
    ip: IntArray,
    fp: FloatArray,
    imu: ImuArrays,
    meas: MeasArrays,
    scr: Scratch,
    ws: PackedWorkspace | None,
    rows: Rows,
    hist: History,
) -> None:
    """``Reprocess.on_imu``, first part: apply the measurements waiting for IMU sample ``i``'s stamp."""
    while st[_NPEND] > 0 and meas[0][hist[_PEND][0]] <= imu[0][i]:
        j = hist[_PEND][0]
        for k in range(1, st[_NPEND]):
            hist[_PEND][k - 1] = hist[_PEND][k]
        st[_NPEND] -= 1
        if meas[0][j] > st[_T]:
            _predict(
                model, x, P, aux, i, meas[0][j], st, imu, fp, scr, ws, counts
            )  # split the step at the stamp
        accepted = _apply(model, j, True, x, P, aux, st, counts, ip, fp, meas, scr, ws, rows)
        if counts[C_STATUS] != STATUS_OK:
            return
        slot = _rp_new_slot(_MEAS, meas[0][j], j, 0, accepted, st, hist, counts)
        if slot < 0 or _rp_place(slot, st[_O1], st, hist, counts) < 0:
            return
    hold(x, P, aux, st, counts, ip, fp, imu, meas, scr, ws, rows, hist)


@njit(cache=True, forceinline=True, error_model="numpy")
def _rp_on_imu(
    model: int,
    i: int,
    x: FloatArray,
    P: FloatArray,
    aux: FloatArray,
    st: IntArray,
    counts: IntArray,
    ip: IntArray,
    fp: FloatArray,
    imu: ImuArrays,
    scr: Scratch,
    ws: PackedWorkspace | None,
    hist: History,
    filt: Filtered,
) -> None:
    """``Reprocess.on_imu``, after :func:`_rp_on_imu_pending`: predict, store, free the old history."""
    if imu[0][i] > st[_T]:
        _predict(model, x, P, aux, i, imu[0][i], st, imu, fp, scr, ws, counts)
    slot = _rp_new_slot(_IMU, imu[0][i], i, 1, -1, st, hist, counts)
    if slot < 0 or _rp_place(slot, st[_O1], st, hist, counts) < 0:
        return
    _rp_snapshot(model, slot, x, P, aux, st, counts, hist, filt)
    # free the history behind the horizon, keeping one restorable entry before it
    limit = st[_T] - ip[IP_HORIZON_NS]
    cut = st[_O0]
    for k in range(st[_O0], st[_O1]):
        if hist[_META][hist[_ORDER][k], _M_T] > limit:
            break
        if hist[_META][hist[_ORDER][k], _M_KIND] == _IMU:
            cut = k
    for k in range(st[_O0], cut):
        hist[_FREE][st[_NFREE]] = hist[_ORDER][k]
        st[_NFREE] += 1
    st[_O0] = cut
    hold(x, P, aux, st, counts, ip, fp, imu, scr, ws, hist, filt)


@njit_borrowing
def _rp_on_measurement(
    model: int,
    j: int,
    x: FloatArray,
    P: FloatArray,
    aux: FloatArray,
    st: IntArray,
    counts: IntArray,
    ip: IntArray,
    fp: FloatArray,
    imu: ImuArrays,
    meas: MeasArrays,
    scr: Scratch,
    ws: PackedWorkspace | None,
    rows: Rows,
    hist: History,
    filt: Filtered,
) -> None:
    """``Reprocess.on_measurement``: wait, apply now, count as too late, or restore and re-run."""
    t_meas, recv_meas = meas[0], meas[1]
    meta, order, pending = hist[0], hist[3], hist[4]
    _rp_start(model, ip[IP_FIRST], x, P, aux, st, hist, filt, counts)
    if counts[C_STATUS] != STATUS_OK:
        return
    t_z = t_meas[j]
    if t_z > st[_T]:  # newer than the filter: applied when the IMU passes it, in (stamp, arrival) order
        n = st[_NPEND]
        pos = n
        while pos > 0 and (
            t_meas[pending[pos - 1]] > t_z
            or (t_meas[pending[pos - 1]] == t_z and recv_meas[pending[pos - 1]] > recv_meas[j])
        ):
            pending[pos] = pending[pos - 1]
            pos -= 1
        pending[pos] = j
        st[_NPEND] = n + 1
        return
    if t_z == st[_T]:
        accepted = _apply(model, j, True, x, P, aux, st, counts, ip, fp, meas, scr, ws, rows)
        if counts[C_STATUS] != STATUS_OK:
            return
        slot = _rp_new_slot(_MEAS, t_z, j, 0, accepted, st, hist, counts)
        if slot >= 0:
            _rp_place(slot, st[_O1], st, hist, counts)
        return
    if st[_T] - t_z > ip[IP_HORIZON_NS]:
        counts[C_TOO_LATE] += 1  # older than the horizon: reported, never applied
        return
    lo, hi = st[_O0], st[_O1]
    while lo < hi:  # bisect_right: insert after everything stamped <= t_z
        mid = (lo + hi) // 2
        if t_z < meta[order[mid], _M_T]:
            hi = mid
        else:
            lo = mid + 1
    pos = lo
    base = -1
    for k in range(pos - 1, st[_O0] - 1, -1):
        if meta[order[k], _M_KIND] == _IMU:
            base = k
            break
    if base < 0:
        counts[C_TOO_LATE] += 1
        return
    if (  # only the ekf carries: _rp_carries keeps the live filter in V[3] and W[6], eskf scratch
        model == MODEL_EKF
        and ip[IP_CARRY] != 0
        and base == pos - 1
        and meta[order[base], _M_T] == t_z
        and _rp_carries(j, pos, st, counts, ip, fp, meas, scr, rows, hist, filt, x, P, aux)
    ):
        return
    if not _restorable(order[base], st, counts, hist):
        return
    _rp_restore(order[base], x, P, aux, st, counts, hist)
    _rp_rerun(model, base + 1, pos, x, P, aux, st, counts, ip, fp, imu, meas, scr, ws, rows, hist, filt)
    if counts[C_STATUS] != STATUS_OK:
        return
    nxt = _rp_next_imu(pos, st, hist)
    if t_z > st[_T] and nxt >= 0:
        _predict(model, x, P, aux, nxt, t_z, st, imu, fp, scr, ws, counts)
    accepted = _apply(model, j, True, x, P, aux, st, counts, ip, fp, meas, scr, ws, rows)
    if counts[C_STATUS] != STATUS_OK:
        return
    slot = _rp_new_slot(_MEAS, t_z, j, 0, accepted, st, hist, counts)
    if slot < 0:
        return
    pos = _rp_place(slot, pos, st, hist, counts)
    if pos < 0:
        return
    _rp_rerun(model, pos + 1, st[_O1], x, P, aux, st, counts, ip, fp, imu, meas, scr, ws, rows, hist, filt)
    hold(x, P, aux, st, counts, ip, fp, imu, meas, scr, ws, rows, hist, filt)
    hold(t_meas, recv_meas, meta, order, pending)


# --------------------------------------------------------------------------- the loop


@njit_borrowing
def _event_loop(
    ip: IntArray,
    fp: FloatArray,
    imu: ImuArrays,
    meas: MeasArrays,
    events: tuple[IntArray, IntArray],
    x: FloatArray,
    P: FloatArray,
    aux: FloatArray,
    scr: Scratch,
    ws: PackedWorkspace | None,
    hist: History,
    st: IntArray,
    truth: Truth,
    out: Outputs,
    filt: Filtered,
    rows: Rows,
    counts: IntArray,
) -> None:
    """The events of :func:`run_events` from the first IMU step on, with the filter set up.

    Everything it touches is an argument, indexed in place (see :func:`estwork.fast.linalg.hold`).
    """
    model = ip[IP_MODEL]
    strategy = ip[IP_STRATEGY]
    first = ip[IP_FIRST]
    t0 = imu[0][first]
    for e in range(events[0].shape[0]):
        i = events[1][e]
        if events[0][e] == 0:
            if i <= first:
                continue
            if strategy == STRATEGY_REPROCESS:
                _rp_start(model, first, x, P, aux, st, hist, filt, counts)
                if counts[C_STATUS] == STATUS_OK and st[_NPEND] > 0:
                    _rp_on_imu_pending(
                        model, i, x, P, aux, st, counts, ip, fp, imu, meas, scr, ws, rows, hist
                    )
                if counts[C_STATUS] == STATUS_OK:
                    _rp_on_imu(model, i, x, P, aux, st, counts, ip, fp, imu, scr, ws, hist, filt)
            elif imu[0][i] > st[_T]:
                _predict(model, x, P, aux, i, imu[0][i], st, imu, fp, scr, ws, counts)
            if counts[C_STATUS] != STATUS_OK:
                counts[C_FAIL_INDEX] = i
                return
            counts[C_STEPS] += 1
            status = _check(x, P)
            if status != STATUS_OK:
                counts[C_STATUS] = status
                counts[C_FAIL_INDEX] = i
                counts[C_FAIL_T_NS] = imu[0][i]
                return
            _record(model, i, x, P, truth, out, scr)
        elif meas[0][i] < t0:
            counts[C_TOO_LATE] += 1  # stamped before the filter starts
        else:
            if strategy == STRATEGY_NAIVE:
                _apply(model, i, True, x, P, aux, st, counts, ip, fp, meas, scr, ws, rows)
            elif strategy == STRATEGY_DROP:
                if st[_T] - meas[0][i] > ip[IP_TOLERANCE_NS]:
                    counts[C_DROPPED] += 1
                else:
                    _apply(model, i, True, x, P, aux, st, counts, ip, fp, meas, scr, ws, rows)
            else:
                _rp_on_measurement(
                    model, i, x, P, aux, st, counts, ip, fp, imu, meas, scr, ws, rows, hist, filt
                )
            if counts[C_STATUS] != STATUS_OK:
                counts[C_FAIL_INDEX] = -1
                return
    hold(ip, fp, imu, meas, events, x, P, aux, scr, ws, hist, st, truth, out, filt, rows, counts)


@njit(cache=True)
def _kept_samples(ip: IntArray, t_imu: IntArray, t_meas: IntArray) -> BoolArray:
    """Which IMU samples' history entries keep their state and covariance, shape (N,) (reprocess).

    All, unless ``IP_LIGHT``: then the initial sample and, for every measurement, the last
    sample stamped at or before it — the only entries that a late measurement restores
    (the base of its carry or re-run: the last IMU entry at or before its stamp).
    """
    if ip[IP_STRATEGY] != STRATEGY_REPROCESS:
        return np.ones(1, np.bool_)
    if ip[IP_LIGHT] == 0:
        return np.ones(t_imu.shape[0], np.bool_)
    kept = np.zeros(t_imu.shape[0], np.bool_)
    kept[ip[IP_FIRST]] = True
    for j in range(t_meas.shape[0]):
        i = np.searchsorted(t_imu, t_meas[j], side="right") - 1
        if i >= 0:
            kept[i] = True
    return kept


@njit(cache=True)
def run_events(
    ip: IntArray,
    fp: FloatArray,
    imu: ImuArrays,
    meas: MeasArrays,
    events: tuple[IntArray, IntArray],
    init: tuple[FloatArray, FloatArray],
    truth: Truth,
    out: Outputs,
    filt: Filtered,
    rows: Rows,
    counts: IntArray,
    capacity: int,
    ws: PackedWorkspace | None,
) -> None:
    """Replay one log: every event in arrival order through the strategy and the model.

    Args:
        ip: Integer parameters (:mod:`estwork.fast.layout`), shape (N_IP,).
        fp: Float parameters, shape (N_FP,).
        imu: ``(t_ns (N,) int64, omega_b, f_b, q_wb)``, the vectors as columns: ``(wx, wy, wz)``,
            ``(ax, ay, az)`` and ``(qx, qy, qz, qw)``, each (N,) float64, read in place.
        meas: ``(t_ns (M,) int64, t_recv_ns (M,) int64, p_ws (M, 3), q_ws (M, 4), r_diag (M, 6))``.
        events: ``(kind (E,) int64, index (E,) int64)`` in arrival order; kind 0 IMU, 1 measurement.
        init: ``(x0 (nx,), P0 (np, np))``.
        truth: ``(p_wb (N, 3), v_wb (N, 3), has_truth (N,) bool)`` for the NEES; the positions and
            velocities are read only where ``has_truth`` (they may be (0, 3) when it is all false).
        out: ``(x (N, nx), var (N, np), nees (N,), done (N,) bool, pv_cov (N, 6, 6) or (0, 6, 6))``,
            written per recorded step (``pv_cov``: P of the position and velocity rows, when kept).
        filt: ``(x (N, nx), var (N, np), done (N,) bool, pv_cov (N, 6, 6) or (0, 6, 6))``: reprocess's
            delay-compensated states (``pv_cov``: P of their position and velocity rows, when kept).
        rows: ``(meas_index (M,) int64, nu (M, 6), var_nu (M, 6), logdet_S (M,), nis (M,), accepted (M,)
            bool)``, in update order (new measurements only).
        counts: Counts and status (``C_*``), shape (N_COUNTS,), zeros on entry.
        capacity: Reprocess history slots.
        ws: ``ukf``/``ukf-eskf``: the sigma-point workspace (:func:`estwork.fast.sigma.sigma_workspace`);
            None for ``ekf``/``eskf``.  Each kind compiles its own specialisation, on first use.
    """
    model = ip[IP_MODEL]
    strategy = ip[IP_STRATEGY]
    first = ip[IP_FIRST]
    t_imu, _, _, q_wb = imu
    t_meas = meas[0]
    x = init[0].copy()
    P = init[1].copy()
    nx, n_p = x.shape[0], P.shape[0]
    aux = np.eye(3)
    scr = (np.zeros((8, 16, 16)), np.zeros((8, 3, 3)), np.zeros((8, 16)), np.zeros(13))
    cap = capacity if strategy == STRATEGY_REPROCESS else 1
    hist = (
        np.zeros((cap, _N_META), np.int64),
        np.zeros((cap, nx + n_p * n_p + 9 + (27 if model == MODEL_EKF else 0))),
        np.arange(cap)[::-1].copy(),
        np.zeros(2 * cap + 8, np.int64),
        np.zeros(max(1, t_meas.shape[0]), np.int64),
        _kept_samples(ip, t_imu, t_meas),
    )
    st = np.zeros(_N_ST, np.int64)
    st[_NFREE] = cap
    t0 = t_imu[first]
    st[_T] = t0
    if model in (MODEL_EKF, MODEL_UKF):
        rotmat_at_into(q_wb, first, aux)  # the sample at t0 gives the attitude input
    _record(model, first, x, P, truth, out, scr)
    _event_loop(ip, fp, imu, meas, events, x, P, aux, scr, ws, hist, st, truth, out, filt, rows, counts)
    hold(x, P, aux, scr, ws, hist, st)


@njit(cache=True)
def history_capacity(t_imu: IntArray, t_meas: IntArray, horizon_ns: int) -> int:
    """Upper bound of the live ``reprocess`` history entries (the pool's size).

    The most IMU stamps, plus the most measurement stamps, that any window of
    ``horizon + largest IMU gap`` ending at an IMU stamp holds, plus 8.

    Args:
        t_imu: IMU stamps from the filter's start [ns], increasing, shape (N,).
        t_meas: Measurement stamps [ns], sorted, shape (M,).
        horizon_ns: The reprocess horizon [ns].
    """
    n = t_imu.shape[0]
    gap = 0
    for k in range(1, n):
        gap = max(gap, t_imu[k] - t_imu[k - 1])
    window = horizon_ns + gap + 1
    n_imu = 1 if n == 0 else 0
    n_meas = 0
    lo = 0
    m_lo = 0
    m_hi = 0
    for k in range(n):
        start = t_imu[k] - window
        while t_imu[lo] < start:
            lo += 1
        n_imu = max(n_imu, k - lo + 1)
        while m_hi < t_meas.shape[0] and t_meas[m_hi] <= t_imu[k]:
            m_hi += 1
        while m_lo < t_meas.shape[0] and t_meas[m_lo] < start:
            m_lo += 1
        n_meas = max(n_meas, m_hi - m_lo)
    return n_imu + n_meas + 8
