"""The built-in models' covariance transitions ``P ← F P Fᵀ`` on the blocks of ``F``, compiled (numba).

Shared by the compiled replay kernels (:mod:`estwork.fast`) and ``horizon``'s output
predictor (:mod:`estwork.oosm.covariance_window`), so that both carry a covariance with
the same arithmetic.  ``F`` is never formed: only its non-identity blocks are.

- The seed family (:func:`estwork.filters.models.seed_F`): ``F = [[I, T I, −½T² B],
  [0, I, −T B], [0, 0, I]]`` on ``[δp, δv, δb_a]`` (``B`` the bias matrix,
  :func:`estwork.filters.models.seed_bias_matrix`), identity on any later block (the lever
  arm), and without the bias blocks for a 6-state model.
- The INS (:func:`estwork.filters.models.ins_F`):
  ``F = [[I, T I, −½T² R[a']×, −½T² R E, ½T³ G], [0, I, −T R[a']×, −T R E, T² G],
  [0, 0, Eᵀ, 0, −T J_r(φ)], [0, 0, 0, I, 0], [0, 0, 0, 0, I]]`` with ``E = Exp(φ)``,
  ``a' = E a`` and ``G = R[a']× E J_r``, held as the blocks ``B[0..5]`` = ``R[a']×``,
  ``R E``, ``Eᵀ``, ``J_r``, scratch, ``T G`` (:func:`ins_blocks_into`).

Importing this module imports numba: import it only where a compiled step runs.
"""

from __future__ import annotations

from numba import njit

from estwork.typing import FloatArray

__all__ = ["ins_blocks_into", "ins_fpft", "seed_fpft"]


@njit(cache=True, forceinline=True, error_model="numpy")
def ins_blocks_into(
    R: FloatArray, E: FloatArray, a0: float, a1: float, a2: float, dt: float, B: FloatArray
) -> None:
    """The INS transition's blocks ``B[0..5]`` (module docstring) over a step of ``dt`` [s].

    Args:
        R: Attitude ``R_wb`` at the step's start, shape (3, 3).
        E: ``Exp(φ)`` of the step's rotation ``φ = (ω − b_g) T``, shape (3, 3).
        a0: Bias-corrected specific force ``a = f − b_a``, x [m/s²].
        a1: y [m/s²].
        a2: z [m/s²].
        dt: Step [s].
        B: Blocks, shape (≥ 6, 3, 3); ``B[3]`` holds ``J_r(φ)`` on entry (and keeps it),
            ``B[4]`` is scratch.  ``R`` and ``E`` may not be any of ``B[0..5]``.
    """
    x = E[0, 0] * a0 + E[0, 1] * a1 + E[0, 2] * a2  # a' = E a
    y = E[1, 0] * a0 + E[1, 1] * a1 + E[1, 2] * a2
    z = E[2, 0] * a0 + E[2, 1] * a1 + E[2, 2] * a2
    for i in range(3):
        for j in range(3):
            B[2, i, j] = E[j, i]  # Eᵀ
    for i in range(3):
        for j in range(3):
            B[1, i, j] = R[i, 0] * E[0, j] + R[i, 1] * E[1, j] + R[i, 2] * E[2, j]  # R E
    K = B[4]
    K[0, 0], K[0, 1], K[0, 2] = 0.0, -z, y  # [a']×
    K[1, 0], K[1, 1], K[1, 2] = z, 0.0, -x
    K[2, 0], K[2, 1], K[2, 2] = -y, x, 0.0
    for i in range(3):
        for j in range(3):
            B[0, i, j] = R[i, 0] * K[0, j] + R[i, 1] * K[1, j] + R[i, 2] * K[2, j]  # R[a']×
    for i in range(3):  # B[4] = E J_r (E = B[2]ᵀ), then B[5] = dt R[a']× E J_r
        for j in range(3):
            B[4, i, j] = B[2, 0, i] * B[3, 0, j] + B[2, 1, i] * B[3, 1, j] + B[2, 2, i] * B[3, 2, j]
    for i in range(3):
        for j in range(3):
            B[5, i, j] = dt * (B[0, i, 0] * B[4, 0, j] + B[0, i, 1] * B[4, 1, j] + B[0, i, 2] * B[4, 2, j])


_ROW = 16  # row stride of the INS scratch blocks: W is (≥ 3, 16, 16), read flat
_BLOCK = _ROW * _ROW


@njit(cache=True, forceinline=True, error_model="numpy")
def _ins_f_rows(Wf: FloatArray, m0: int, o0: int, n: int, dt: float, half: float, B: FloatArray) -> None:
    """``out[0:9, 0:n] = (F M)[0:9, 0:n]``: the rows of the INS ``F`` that are not identity.

    ``M`` (15 rows) and ``out`` (9 rows) are scratch blocks of the flat ``Wf`` at offsets ``m0``
    and ``o0``, rows ``_ROW`` apart.  Row ``r`` of the result is a combination of the rows of
    ``M`` with F's row ``r`` as coefficients, so the inner loop runs along rows; with every
    row at a constant distance from one base, the compiler knows where the loads and stores
    lie and vectorises it.  ``B`` holds the blocks of :func:`ins_blocks_into`.
    """
    for r in range(3):
        a0, a1, a2 = B[0, r, 0], B[0, r, 1], B[0, r, 2]
        b0, b1, b2 = B[1, r, 0], B[1, r, 1], B[1, r, 2]
        g0, g1, g2 = B[5, r, 0], B[5, r, 1], B[5, r, 2]
        e0, e1, e2 = B[2, r, 0], B[2, r, 1], B[2, r, 2]
        j0, j1, j2 = B[3, r, 0], B[3, r, 1], B[3, r, 2]
        for c in range(n):
            m6, m7, m8 = Wf[m0 + 6 * _ROW + c], Wf[m0 + 7 * _ROW + c], Wf[m0 + 8 * _ROW + c]
            m12, m13, m14 = Wf[m0 + 12 * _ROW + c], Wf[m0 + 13 * _ROW + c], Wf[m0 + 14 * _ROW + c]
            s_th = a0 * m6 + a1 * m7 + a2 * m8
            s_ba = b0 * Wf[m0 + 9 * _ROW + c] + b1 * Wf[m0 + 10 * _ROW + c] + b2 * Wf[m0 + 11 * _ROW + c]
            s_bg = g0 * m12 + g1 * m13 + g2 * m14
            m_v = Wf[m0 + (3 + r) * _ROW + c]
            Wf[o0 + r * _ROW + c] = Wf[m0 + r * _ROW + c] + dt * m_v - half * (s_th + s_ba - s_bg)
            Wf[o0 + (3 + r) * _ROW + c] = m_v - dt * (s_th + s_ba - s_bg)
            e_th = e0 * m6 + e1 * m7 + e2 * m8
            j_bg = j0 * m12 + j1 * m13 + j2 * m14
            Wf[o0 + (6 + r) * _ROW + c] = e_th - dt * j_bg


@njit(cache=True, forceinline=True, error_model="numpy")
def ins_fpft(P: FloatArray, W: FloatArray, dt: float, half: float, B: FloatArray) -> None:
    """``P = F P Fᵀ`` in place for the INS transition (``P`` symmetric, 15×15), on its blocks.

    With ``A = F P``: the bias rows of F are identity, so ``P'[0:9, 9:15] = A[0:9, 9:15]``,
    ``P'[9:15, 9:15]`` is unchanged and ``P'[9:15, 0:9]`` is the transpose of the former
    (P' is symmetric); ``P'[0:9, 0:9] = (F Aᵀ)[0:9, 0:9]ᵀ``.  Two row-combination passes
    (9 × 15 and 9 × 9) and three small transposes instead of two dense 15 × 15 products.
    P is copied into the scratch first, so that both passes read one flat array.

    Args:
        P: Covariance (15, 15), symmetric, updated in place.
        W: Scratch, C-contiguous, shape (≥ 3, 16, 16).
        dt: Step ``T`` [s].
        half: ``½ T²``.
        B: The blocks of :func:`ins_blocks_into`.
    """
    Wf = W.reshape(W.size)
    m, a, t = 0, _BLOCK, 2 * _BLOCK  # P's copy (later C), A, T = A[0:9]ᵀ
    for r in range(15):
        for c in range(15):
            Wf[m + r * _ROW + c] = P[r, c]
    _ins_f_rows(Wf, m, a, 15, dt, half, B)  # A[0:9] = (F P)[0:9]; A[9:15] would be P[9:15]
    for r in range(9):
        for c in range(15):
            Wf[t + c * _ROW + r] = Wf[a + r * _ROW + c]
    _ins_f_rows(Wf, t, m, 9, dt, half, B)  # C[q, r] = (F Aᵀ)[q, r] = (A Fᵀ)[r, q] = P'[r, q]
    for r in range(9):
        for q in range(9):
            P[r, q] = Wf[m + q * _ROW + r]
        for c in range(9, 15):
            P[r, c] = Wf[a + r * _ROW + c]
            P[c, r] = Wf[a + r * _ROW + c]


@njit(cache=True, forceinline=True, error_model="numpy")
def seed_fpft(P: FloatArray, n: int, dt: float, half: float, B: FloatArray, A: FloatArray) -> None:
    """``P = F P Fᵀ`` in place for the seed transition on ``n`` states (6, 9 or 12), on its blocks.

    With ``C = −½T² B`` and ``D = −T B`` the only non-trivial blocks (none when ``n`` is 6).

    Args:
        P: Covariance (n, n), updated in place (any square matrix: no symmetry is assumed).
        n: States: 6 (p, v), 9 (and b_a) or 12 (and the lever arm, which F leaves).
        dt: Step ``T`` [s].
        half: ``½ T²``.
        B: The bias matrix, shape (3, 3) (unused when ``n`` is 6).
        A: Scratch, shape (≥ n, ≥ n).
    """
    nb = n >= 9
    for c in range(n):
        for r in range(3):
            cb = B[r, 0] * P[6, c] + B[r, 1] * P[7, c] + B[r, 2] * P[8, c] if nb else 0.0
            A[r, c] = P[r, c] + dt * P[3 + r, c] - half * cb
            A[3 + r, c] = P[3 + r, c] - dt * cb
        for r in range(6, n):
            A[r, c] = P[r, c]
    for r in range(n):
        for a in range(3):
            tb = A[r, 6] * B[a, 0] + A[r, 7] * B[a, 1] + A[r, 8] * B[a, 2] if nb else 0.0
            P[r, a] = A[r, a] + dt * A[r, 3 + a] - half * tb
            P[r, 3 + a] = A[r, 3 + a] - dt * tb
        for a in range(6, n):
            P[r, a] = A[r, a]
