"""``horizon``'s online covariance over its window of buffered samples, compiled (numba).

The output predictor (:mod:`estwork.oosm.output_predictor`) keeps, for each raw state of
its window, the step of the filter's model into it: the transition's blocks
(:mod:`estwork.filters.transitions`) and the step's ``Q``, in row ``k`` of two arrays
indexed like the predictor's lists of states:

- ``blk`` (cap, :data:`ROW`): the INS blocks ``R[a']×``, ``R E``, ``Eᵀ``, ``J_r``, ``T G``
  (9 each, row-major), or the seed family's bias matrix ``B`` in the first 9; the step ``T``
  [s] in column :data:`DT` (0: no step into that state, the window's first);
- ``qw`` (cap, m, m): the step's process noise.

:func:`ins_step` (the INS predictor's whole step: its state too) and :func:`seed_step`
write a row and carry the online covariance through it (``P ← F P Fᵀ + Q``);
:func:`anchor` propagates the delayed filter's covariance afresh over rows ``lo … hi − 1``;
:func:`follow` adds what an update of the delayed filter changed, carried over the rest of
the window.  ``W`` (≥ 3, 16, 16) and ``M`` (≥ 8, 3, 3) are scratch.

Importing this module imports numba: the predictor imports it when it first carries a
covariance.
"""

from __future__ import annotations

from numba import njit

from estwork.conventions import (
    Mat3f,
    Quatf,
    Vec3f,
    quat_exp_floats,
    quat_multiply_floats,
    quat_normalize_floats,
    quat_to_rotmat_floats,
    right_jacobian_floats,
)
from estwork.filters.transitions import ins_blocks_into, ins_fpft, seed_fpft
from estwork.oosm.output_predictor import raw_step
from estwork.typing import FloatArray

__all__ = ["DT", "ROW", "anchor", "follow", "ins_step", "seed_step"]

ROW = 46
"""Columns of a ``blk`` row: five 3×3 blocks and the step."""
DT = 45
"""Column of the step [s]."""

RawState = tuple[float, float, float, float, float, float, float, float, float, float]
"""A predictor state ``(u, r, q)`` (:mod:`estwork.oosm.output_predictor`)."""

# the plain-float helpers the Python path uses, compiled as they are
_qexp = njit(cache=True)(quat_exp_floats)
_qmul = njit(cache=True)(quat_multiply_floats)
_qunit = njit(cache=True)(quat_normalize_floats)
_rotmat = njit(cache=True)(quat_to_rotmat_floats)
_rjac = njit(cache=True)(right_jacobian_floats)
_raw_step = njit(cache=True)(raw_step)


@njit(cache=True, error_model="numpy")
def _add(P: FloatArray, Q: FloatArray, n: int) -> None:
    """``P += Q`` on the leading (n, n)."""
    for r in range(n):
        for c in range(n):
            P[r, c] += Q[r, c]


@njit(cache=True, error_model="numpy")
def _step_row(
    P: FloatArray, blk: FloatArray, k: int, ins: bool, n: int, W: FloatArray, M: FloatArray
) -> None:
    """``P = F P Fᵀ`` with the ``F`` of row ``k`` (nothing when it holds no step)."""
    dt = blk[k, DT]
    if dt <= 0.0:
        return
    half = 0.5 * dt * dt
    if ins:
        for b, slot in enumerate((0, 1, 2, 3, 5)):
            for i in range(3):
                for j in range(3):
                    M[slot, i, j] = blk[k, 9 * b + 3 * i + j]
        ins_fpft(P, W, dt, half, M)
    else:
        for i in range(3):
            for j in range(3):
                M[0, i, j] = blk[k, 3 * i + j]
        seed_fpft(P, n, dt, half, M[0], W[0])


@njit(cache=True, error_model="numpy")
def ins_step(
    P: FloatArray,
    carry: bool,
    s: tuple[float, ...],
    dq: Quatf,
    w: Vec3f,
    a: Vec3f,
    dt: float,
    Q: FloatArray,
    blk: FloatArray,
    qw: FloatArray,
    k: int,
    W: FloatArray,
    M: FloatArray,
) -> RawState:
    """The INS predictor's step from raw state ``s``, its row ``k``, and with ``carry`` ``P ← F P Fᵀ + Q``.

    The state as :meth:`~estwork.oosm.output_predictor.OutputPredictor.step` integrates it
    (``q' = q ⊗ Exp(φ)``, ``φ = w T``, the force in the frame of ``q'``:
    :func:`~estwork.oosm.output_predictor.raw_step`); ``F`` at the corrected attitude the step
    starts from, ``R(δq ⊗ q)``.

    Args:
        P: Online covariance (15, 15), updated in place when ``carry``.
        carry: Whether ``P`` is carried (False: it is anchored afresh later).
        s: Raw state ``(u, r, q)`` before the step.
        dq: Attitude part of the accumulated correction ``G`` (x, y, z, w).
        w: Bias-corrected angular rate ``ω − b_g`` [rad/s].
        a: Bias-corrected specific force ``f − b_a`` [m/s²].
        dt: Step [s].
        Q: The step's process noise (15, 15).
        blk: Block rows (module docstring).
        qw: Process-noise rows.
        k: The row of the new state.
        W: Scratch.
        M: Scratch.

    Returns:
        The raw state after the step.
    """
    phi = (w[0] * dt, w[1] * dt, w[2] * dt)
    dq_phi = _qexp(phi)
    q = (s[6], s[7], s[8], s[9])
    q_new = _qunit(_qmul(q, dq_phi))
    u = _raw_step(s, _rotmat(q_new), a, dt)
    R, E, J = _rotmat(_qunit(_qmul(dq, q))), _rotmat(dq_phi), _rjac(phi)
    for i in range(3):
        for j in range(3):
            M[6, i, j] = R[3 * i + j]
            M[7, i, j] = E[3 * i + j]
            M[3, i, j] = J[3 * i + j]
    ins_blocks_into(M[6], M[7], a[0], a[1], a[2], dt, M)
    for b, slot in enumerate((0, 1, 2, 3, 5)):
        for i in range(3):
            for j in range(3):
                blk[k, 9 * b + 3 * i + j] = M[slot, i, j]
    blk[k, DT] = dt
    qw[k, :, :] = Q
    if carry:
        ins_fpft(P, W, dt, 0.5 * dt * dt, M)
        _add(P, Q, 15)
    return (u[0], u[1], u[2], u[3], u[4], u[5], q_new[0], q_new[1], q_new[2], q_new[3])


@njit(cache=True, error_model="numpy")
def seed_step(
    P: FloatArray,
    carry: bool,
    B: Mat3f,
    dt: float,
    Q: FloatArray,
    blk: FloatArray,
    qw: FloatArray,
    k: int,
    n: int,
    W: FloatArray,
    M: FloatArray,
) -> None:
    """Row ``k`` of the seed family (``n`` states): the step of ``dt`` [s] with bias matrix ``B``.

    With ``carry``, ``P ← F P Fᵀ + Q`` (see :func:`ins_step` for the arguments).
    """
    for i in range(9):
        blk[k, i] = B[i]
    blk[k, DT] = dt
    qw[k, :, :] = Q
    if carry:
        _step_row(P, blk, k, False, n, W, M)
        _add(P, Q, n)


@njit(cache=True, error_model="numpy")
def _window(
    P: FloatArray,
    blk: FloatArray,
    qw: FloatArray,
    lo: int,
    hi: int,
    add_q: bool,
    ins: bool,
    n: int,
    W: FloatArray,
    M: FloatArray,
) -> None:
    """``P`` carried through rows ``lo … hi − 1`` (with their ``Q`` when ``add_q``)."""
    for k in range(lo, hi):
        if blk[k, DT] <= 0.0:
            continue
        _step_row(P, blk, k, ins, n, W, M)
        if add_q:
            _add(P, qw[k], n)


@njit(cache=True, error_model="numpy")
def _symmetrise(P: FloatArray, n: int) -> None:
    for r in range(n):
        for c in range(r + 1, n):
            s = 0.5 * (P[r, c] + P[c, r])
            P[r, c] = s
            P[c, r] = s


@njit(cache=True, error_model="numpy")
def anchor(
    P: FloatArray,
    P_d: FloatArray,
    blk: FloatArray,
    qw: FloatArray,
    lo: int,
    hi: int,
    ins: bool,
    W: FloatArray,
    M: FloatArray,
) -> None:
    """``P = P_d`` propagated through rows ``lo … hi − 1`` with their ``Q``, symmetrised.

    Args:
        P: Out: the online covariance (n, n).
        P_d: The delayed filter's covariance (n, n).
        blk: Block rows.
        qw: Process-noise rows.
        lo: First row of the window after the filter's state.
        hi: One past the newest row.
        ins: The INS family (else the seed family).
        W: Scratch.
        M: Scratch.
    """
    n = P.shape[0]
    for r in range(n):
        for c in range(n):
            P[r, c] = P_d[r, c]
    _window(P, blk, qw, lo, hi, True, ins, n, W, M)
    _symmetrise(P, n)


@njit(cache=True, error_model="numpy")
def follow(
    P: FloatArray,
    P_d: FloatArray,
    P_d_old: FloatArray,
    blk: FloatArray,
    qw: FloatArray,
    passed: int,
    lo: int,
    hi: int,
    ins: bool,
    T: FloatArray,
    D: FloatArray,
    W: FloatArray,
    M: FloatArray,
) -> None:
    """``P += Φ D Φᵀ``, ``D = P_d − T(P_d_old)``, after the delayed filter passed rows ``passed … lo − 1``.

    ``T`` carries ``P_d_old`` (the filter's covariance before) through the passed rows with
    their ``Q`` (what the window predicted for the filter), ``Φ`` is the product of the
    ``F`` of rows ``lo … hi − 1``; the result is symmetrised.

    Args:
        P: The online covariance (n, n), updated in place.
        P_d: The delayed filter's covariance now (n, n).
        P_d_old: Its covariance at the previous call (n, n).
        blk: Block rows.
        qw: Process-noise rows.
        passed: First row the filter passed.
        lo: First row after the filter's state.
        hi: One past the newest row.
        ins: The INS family (else the seed family).
        T: Scratch (n, n), C-ordered like ``P`` (one compiled variant of the window for both).
        D: Scratch (n, n), C-ordered.
        W: Scratch.
        M: Scratch.
    """
    n = P.shape[0]
    anchor(T, P_d_old, blk, qw, passed, lo, ins, W, M)
    for r in range(n):
        for c in range(n):
            D[r, c] = P_d[r, c] - T[r, c]
    _symmetrise(D, n)
    _window(D, blk, qw, lo, hi, False, ins, n, W, M)
    _add(P, D, n)
    _symmetrise(P, n)
