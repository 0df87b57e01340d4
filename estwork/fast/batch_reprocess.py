"""``reprocess`` for N noise tunings of the ``ekf`` in one compiled pass.

The history is that of :mod:`estwork.fast.loop` (entries in a slot pool ordered by an
index array; a late measurement restores the IMU entry before its stamp and re-runs
what follows): which entries exist, when a measurement is restored to and what is
re-run depend on the stamps alone, so the control flow is shared by every tuning and
only the snapshots are per tuning (``x (9, N)``, ``P (9, 9, N)``, the gate state and
the gate's decision counts); the attitude input ``R_wb`` of a snapshot is shared.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from estwork.fast.batch import Noise, Rows, Work, _apply, _check, _predict, _record, _row
from estwork.fast.layout import (
    C_APPLIED,
    C_GATED,
    C_READMITTED,
    C_REJECTED,
    C_REPROCESSED,
    C_STATUS,
    C_STEPS,
    C_TOO_LATE,
    IP_FIRST,
    IP_HORIZON_NS,
    STATUS_CAPACITY,
    STATUS_OK,
)
from estwork.fast.linalg import cut_start, rotmat_into, slerp_rotmat_of
from estwork.typing import BoolArray, FloatArray, IntArray

__all__ = ["run_batch_reprocess_events"]

ImuArrays = tuple[IntArray, FloatArray, FloatArray]  # t_ns (n,), f_b (n, 3), q_wb (n, 4)
MeasArrays = tuple[IntArray, FloatArray, FloatArray, BoolArray]  # t_ns, p_ws, var, var ok
Outputs = tuple[FloatArray, FloatArray, BoolArray, FloatArray]
Filtered = tuple[FloatArray, FloatArray, BoolArray, FloatArray]
# x (N, n, 9) or (0, …), var, done (n,), pv_cov (N, n, 6, 6) or (0, …)
History = tuple[IntArray, IntArray, IntArray, IntArray]  # meta (cap, 5), free (cap,), order, pending (M,)
Snaps = tuple[FloatArray, FloatArray, FloatArray, IntArray, IntArray]
# x (cap, 9, N), P (cap, 9, 9, N), R (cap, 3, 3), gate state (cap, 3, N), decision counts (cap, 4, N)

_T = 0  # filter time [ns]
_NFREE = 1
_O0 = 2  # live entries are order[_O0:_O1]
_O1 = 3
_NPEND = 4
_N_ST = 5

_M_T = 0  # entry stamp [ns]
_M_KIND = 1  # _IMU or _MEAS
_M_REF = 2  # IMU or measurement index
_M_HAS_IMU = 3  # an IMU entry with a sample (0 for the initial entry)
_M_TCUR = 4  # IMU entries: filter time of the snapshot [ns]
_N_META = 5

_IMU = 0
_MEAS = 1
_DECISIONS = (C_APPLIED, C_GATED, C_REJECTED, C_READMITTED)


@njit(cache=True, inline="always")
def _step(
    x: FloatArray,
    P: FloatArray,
    R: FloatArray,
    i: int,
    t_to: int,
    st: IntArray,
    imu: ImuArrays,
    fp: FloatArray,
    noise: Noise,
    T: FloatArray,
) -> None:
    """Predict every tuning to ``t_to`` [ns] with IMU sample ``i`` held over the step.

    A step cut at a measurement stamp leaves the attitude input slerped to the cut (as
    :func:`estwork.fast.loop._predict` and ``SeedEkf.predict``); cut where the filter is, nothing.
    """
    t_imu, f_b, q_wb = imu
    t_from, t_i = st[_T], t_imu[i]
    if t_to < t_i and t_to == t_from:
        return
    _predict(x, P, R, q_wb[i], f_b[i], (t_to - t_from) * 1e-9, fp, noise[0], T)
    if t_from < t_to < t_i and i > 0:
        j = cut_start(t_imu, i)
        a, b = q_wb[j], q_wb[i]
        s = (t_to - t_imu[j]) / (t_i - t_imu[j])
        slerp_rotmat_of(a[0], a[1], a[2], a[3], b[0], b[1], b[2], b[3], s, R)
    st[_T] = t_to


@njit(cache=True, inline="always")
def _new_slot(
    kind: int, t: int, ref: int, has_imu: int, st: IntArray, hist: History, counts: IntArray
) -> int:
    """A free slot filled with an entry's metadata, or -1 (``STATUS_CAPACITY``)."""
    meta, free = hist[0], hist[1]
    if st[_NFREE] == 0:
        counts[C_STATUS] = STATUS_CAPACITY
        return -1
    st[_NFREE] -= 1
    slot = free[st[_NFREE]]
    meta[slot, _M_T] = t
    meta[slot, _M_KIND] = kind
    meta[slot, _M_REF] = ref
    meta[slot, _M_HAS_IMU] = has_imu
    return int(slot)


@njit(cache=True, inline="always")
def _place(slot: int, pos: int, st: IntArray, hist: History, counts: IntArray) -> int:
    """Insert ``slot`` at order position ``pos``; returns its position (after compaction) or -1."""
    order = hist[2]
    if st[_O1] == order.shape[0]:
        o0 = st[_O0]
        if o0 == 0:
            counts[C_STATUS] = STATUS_CAPACITY
            return -1
        for k in range(o0, st[_O1]):
            order[k - o0] = order[k]
        st[_O1] -= o0
        st[_O0] = 0
        pos -= o0
    for k in range(st[_O1], pos, -1):
        order[k] = order[k - 1]
    order[pos] = slot
    st[_O1] += 1
    return pos


@njit(cache=True)
def _snapshot(
    slot: int,
    x: FloatArray,
    P: FloatArray,
    R: FloatArray,
    gate_st: IntArray,
    st: IntArray,
    counts_n: IntArray,
    hist: History,
    snaps: Snaps,
    filt: Filtered,
) -> None:
    """Store every tuning's filter, gate state and decision counts; refresh the delay-compensated rows."""
    s_x, s_p, s_r, s_gate, s_dec = snaps
    s_x[slot] = x
    s_p[slot] = P
    s_r[slot] = R
    s_gate[slot] = gate_st
    for d in range(4):
        s_dec[slot, d] = counts_n[_DECISIONS[d]]
    meta = hist[0]
    meta[slot, _M_TCUR] = st[_T]
    filt_x, filt_var, filt_done, filt_pv = filt
    ref = meta[slot, _M_REF]
    filt_done[ref] = True
    if filt_x.shape[0] > 0:
        for n in range(x.shape[1]):
            for i in range(9):
                filt_x[n, ref, i] = x[i, n]
                filt_var[n, ref, i] = P[i, i, n]
    if filt_pv.shape[0] > 0:
        for n in range(x.shape[1]):
            for i in range(6):
                for j in range(6):
                    filt_pv[n, ref, i, j] = P[i, j, n]


@njit(cache=True)
def _restore(
    slot: int,
    x: FloatArray,
    P: FloatArray,
    R: FloatArray,
    gate_st: IntArray,
    st: IntArray,
    counts_n: IntArray,
    hist: History,
    snaps: Snaps,
) -> None:
    """Go back to an IMU entry's snapshot: filters, gate states, decision counts, filter time."""
    s_x, s_p, s_r, s_gate, s_dec = snaps
    x[:] = s_x[slot]
    P[:] = s_p[slot]
    R[:] = s_r[slot]
    gate_st[:] = s_gate[slot]
    for d in range(4):
        counts_n[_DECISIONS[d]] = s_dec[slot, d]
    st[_T] = hist[0][slot, _M_TCUR]


@njit(cache=True, inline="always")
def _next_imu(start: int, st: IntArray, hist: History) -> int:
    """IMU index of the first entry at or after order position ``start`` that has a sample."""
    meta, order = hist[0], hist[2]
    for k in range(start, st[_O1]):
        slot = order[k]
        if meta[slot, _M_KIND] == _IMU and meta[slot, _M_HAS_IMU] != 0:
            return int(meta[slot, _M_REF])
    return -1


@njit(cache=True, error_model="numpy")
def run_batch_reprocess_events(
    ip: IntArray,
    fp: FloatArray,
    noise: Noise,
    imu: ImuArrays,
    meas: MeasArrays,
    events: tuple[IntArray, IntArray],
    init: tuple[FloatArray, FloatArray],
    out: Outputs,
    filt: Filtered,
    rows: Rows,
    loglik: FloatArray,
    counts: IntArray,
    counts_n: IntArray,
    capacity: int,
) -> None:
    """Replay one log through the ``ekf`` with ``reprocess`` for N tunings at once.

    Args are those of :func:`estwork.fast.batch.run_batch_events`, and:
        filt: ``(x (N, n, 9) or (0, n, 9), var like x, done (n,) bool)``: the delay-compensated states.
        capacity: History slots; an overflow sets ``counts[C_STATUS]`` to ``STATUS_CAPACITY``.
    """
    first = ip[IP_FIRST]
    horizon = ip[IP_HORIZON_NS]
    t_imu, _, q_wb = imu
    t_meas = meas[0]
    ev_kind, ev_index = events
    x = init[0].copy()
    P = init[1].copy()
    n_tun = x.shape[1]
    R = np.eye(3)
    T = np.zeros((9, 9, n_tun))
    work: Work = (
        np.zeros((9, 3, n_tun)),
        np.zeros((9, 9, n_tun)),
        np.zeros((24, n_tun)),
        np.zeros(n_tun, np.bool_),
    )
    sums = np.zeros((3, n_tun))
    gate_st = np.zeros((3, n_tun), np.int64)
    cap = capacity
    hist = (
        np.zeros((cap, _N_META), np.int64),
        np.arange(cap)[::-1].copy(),
        np.zeros(2 * cap + 8, np.int64),
        np.zeros(max(1, t_meas.shape[0]), np.int64),
    )
    snaps = (
        np.zeros((cap, 9, n_tun)),
        np.zeros((cap, 9, 9, n_tun)),
        np.zeros((cap, 3, 3)),
        np.zeros((cap, 3, n_tun), np.int64),
        np.zeros((cap, 4, n_tun), np.int64),
    )
    meta, free, order, pending = hist
    st = np.zeros(_N_ST, np.int64)
    st[_NFREE] = cap
    t0 = t_imu[first]
    st[_T] = t0
    rotmat_into(q_wb[first], R)  # the sample at t0 gives the attitude input
    _record(first, x, P, out)
    # Reprocess._start: the initial state as the first restorable entry
    slot = _new_slot(_IMU, t0, first, 0, st, hist, counts)
    _place(slot, st[_O1], st, hist, counts)
    _snapshot(slot, x, P, R, gate_st, st, counts_n, hist, snaps, filt)
    for e in range(ev_kind.shape[0]):
        i = ev_index[e]
        if ev_kind[e] == 0:
            if i <= first:
                continue
            # Reprocess.on_imu: apply pending measurements at their stamps, predict, store
            while st[_NPEND] > 0 and t_meas[pending[0]] <= t_imu[i]:
                j = pending[0]
                for k in range(1, st[_NPEND]):
                    pending[k - 1] = pending[k]
                st[_NPEND] -= 1
                if t_meas[j] > st[_T]:
                    _step(x, P, R, i, t_meas[j], st, imu, fp, noise, T)  # split the step at the stamp
                _apply(j, x, P, R, gate_st, ip, fp, meas, noise, work, counts_n, st[_T])
                _row(j, work[2], rows, loglik, counts)
                slot = _new_slot(_MEAS, t_meas[j], j, 0, st, hist, counts)
                if slot < 0 or _place(slot, st[_O1], st, hist, counts) < 0:
                    return
            if t_imu[i] > st[_T]:
                _step(x, P, R, i, t_imu[i], st, imu, fp, noise, T)
            slot = _new_slot(_IMU, t_imu[i], i, 1, st, hist, counts)
            if slot < 0 or _place(slot, st[_O1], st, hist, counts) < 0:
                return
            _snapshot(slot, x, P, R, gate_st, st, counts_n, hist, snaps, filt)
            # free the history behind the horizon, keeping one restorable entry before it
            limit = st[_T] - horizon
            cut = st[_O0]
            for k in range(st[_O0], st[_O1]):
                if meta[order[k], _M_T] > limit:
                    break
                if meta[order[k], _M_KIND] == _IMU:
                    cut = k
            for k in range(st[_O0], cut):
                free[st[_NFREE]] = order[k]
                st[_NFREE] += 1
            st[_O0] = cut
            counts[C_STEPS] += 1
            _check(x, P, i, t_imu[i], sums, counts_n)
            _record(i, x, P, out)
            continue
        t_z = t_meas[i]
        if t_z < t0:
            counts[C_TOO_LATE] += 1  # stamped before the filter starts
            continue
        if t_z > st[_T]:  # newer than the filter: applied when the IMU passes it, in (stamp, arrival) order
            n = st[_NPEND]
            pos = n
            while pos > 0 and t_meas[pending[pos - 1]] > t_z:  # arrival order is event order on ties
                pending[pos] = pending[pos - 1]
                pos -= 1
            pending[pos] = i
            st[_NPEND] = n + 1
            continue
        if t_z == st[_T]:
            _apply(i, x, P, R, gate_st, ip, fp, meas, noise, work, counts_n, st[_T])
            _row(i, work[2], rows, loglik, counts)
            slot = _new_slot(_MEAS, t_z, i, 0, st, hist, counts)
            if slot < 0 or _place(slot, st[_O1], st, hist, counts) < 0:
                return
            continue
        if st[_T] - t_z > horizon:
            counts[C_TOO_LATE] += 1  # older than the horizon: reported, never applied
            continue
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
            continue
        _restore(order[base], x, P, R, gate_st, st, counts_n, hist, snaps)
        _rerun(base + 1, pos, x, P, R, gate_st, st, counts, counts_n, ip, fp, noise, imu, meas, work, T, hist,
               snaps, filt)  # fmt: skip
        nxt = _next_imu(pos, st, hist)
        if t_z > st[_T] and nxt >= 0:
            _step(x, P, R, nxt, t_z, st, imu, fp, noise, T)
        _apply(i, x, P, R, gate_st, ip, fp, meas, noise, work, counts_n, st[_T])
        _row(i, work[2], rows, loglik, counts)
        slot = _new_slot(_MEAS, t_z, i, 0, st, hist, counts)
        if slot < 0:
            return
        pos = _place(slot, pos, st, hist, counts)
        if pos < 0:
            return
        _rerun(pos + 1, st[_O1], x, P, R, gate_st, st, counts, counts_n, ip, fp, noise, imu, meas, work, T,
               hist, snaps, filt)  # fmt: skip
    if counts[C_STATUS] != STATUS_OK:
        return


@njit(cache=True, error_model="numpy")
def _rerun(
    a: int,
    b: int,
    x: FloatArray,
    P: FloatArray,
    R: FloatArray,
    gate_st: IntArray,
    st: IntArray,
    counts: IntArray,
    counts_n: IntArray,
    ip: IntArray,
    fp: FloatArray,
    noise: Noise,
    imu: ImuArrays,
    meas: MeasArrays,
    work: Work,
    T: FloatArray,
    hist: History,
    snaps: Snaps,
    filt: Filtered,
) -> None:
    """``Reprocess._rerun``: run entries ``order[a:b]`` again, refreshing snapshots (no new rows)."""
    t_imu = imu[0]
    t_meas = meas[0]
    meta, order = hist[0], hist[2]
    for k in range(a, b):
        slot = order[k]
        if meta[slot, _M_KIND] == _IMU:
            i = meta[slot, _M_REF]
            if t_imu[i] > st[_T]:
                _step(x, P, R, i, t_imu[i], st, imu, fp, noise, T)
                counts[C_REPROCESSED] += 1
            _snapshot(slot, x, P, R, gate_st, st, counts_n, hist, snaps, filt)
        else:
            j = meta[slot, _M_REF]
            nxt = _next_imu(k + 1, st, hist)
            if t_meas[j] > st[_T] and nxt >= 0:
                _step(x, P, R, nxt, t_meas[j], st, imu, fp, noise, T)
            _apply(j, x, P, R, gate_st, ip, fp, meas, noise, work, counts_n, st[_T])  # the gate decides again
