"""The error-state INS (``eskf``) as compiled block-structured steps.

State space: nominal ``x = [p_wb(3), v_wb(3), q_wb(4), b_a(3), b_g(3)]`` (16) and the
covariance ``P`` (15×15) of ``δx = [δp, δv, δθ, δb_a, δb_g]``.  Same equations as
:class:`estwork.filters.eskf.Eskf` (``ins_propagate``, ``ins_F``, ``ins_Q``,
``position_H_ins``/``pose_H_ins``, filterpy's Joseph update, injection and reset),
written on the blocks of

    F = [[I, T I, -½T² R[a']×, -½T² R E, ½T³ G],
         [0, I,   -T R[a']×,   -T R E,   T² G],
         [0, 0,   Eᵀ,   0, -J_r(wT) T],
         [0, 0, 0, I, 0], [0, 0, 0, 0, I]],

with ``E = Exp(wT)``, ``a' = E a`` (the sample's specific force taken in the frame at the
step's end, :func:`~estwork.filters.models.ins_propagate`) and ``G = R[a']× E J_r(wT)``,

and of ``H``, whose only non-zero columns are those of δp and δθ.  Scratch: ``W``
(≥ 8, 16, 16), ``M`` (≥ 8, 3, 3), ``V`` (≥ 7, 16).
"""

from __future__ import annotations

import math

from numba import njit

from estwork.fast.ekf import block_var, kinematic_q
from estwork.fast.layout import (
    FP_BA_D2,
    FP_BA_STEP,
    FP_BG_D2,
    FP_BG_STEP,
    FP_GRAVITY,
    FP_P_BS,
    FP_Q_BS,
    FP_TH_D2,
    FP_TH_STEP,
)
from estwork.fast.linalg import (
    hold,
    innovation_covariance_out,
    inverse_into,
    nis_cholesky,
    njit_borrowing,
    qexp_into,
    qexp_jr_into,
    qlog_into,
    qmul_into,
    rotmat_into,
    skew_into,
)
from estwork.filters.transitions import ins_blocks_into, ins_fpft
from estwork.typing import FloatArray, FloatColumns

__all__ = ["ESKF_NP", "ESKF_NX", "eskf_predict", "eskf_update"]

ESKF_NX = 16
"""Size of the nominal state."""
ESKF_NP = 15
"""Size of the error state and of the covariance."""

_COLS = (0, 1, 2, 6, 7, 8)  # the columns of δp and δθ, the only ones H touches


@njit(cache=True, forceinline=True, error_model="numpy")
def eskf_predict(
    x: FloatArray,
    P: FloatArray,
    omega_b: FloatColumns,
    f_b: FloatColumns,
    k: int,
    dt: float,
    fp: FloatArray,
    W: FloatArray,
    M: FloatArray,
    V: FloatArray,
) -> None:
    """Propagate the nominal state and ``P = F P Fᵀ + Q`` over ``dt`` [s] with IMU sample ``k``.

    Args:
        x: Nominal state (16,), updated in place.
        P: Error covariance (15, 15), updated in place.
        omega_b: Gyro ω_wb_b [rad/s], columns (x, y, z) of shape (N,).
        f_b: Specific force [m/s²], columns (x, y, z) of shape (N,).
        k: The sample (index into the columns of ``omega_b`` and ``f_b``).
        dt: Step [s]; zero does nothing.
        fp: Float parameters.
        W: Scratch.
        M: Scratch.
        V: Scratch.
    """
    if dt == 0.0:
        return
    # M[0] = R [a']×, M[1] = R E, M[2] = Eᵀ, M[3] = J_r(φ), M[4] scratch, M[5] = dt G with
    # E = Exp(φ), a' = E a, G = R[a']× E J_r (ins_blocks_into, from R in M[6] and E in M[7]);
    # V[0] = a = f − b_a, V[1] = φ = (ω − b_g) T, V[2] = Exp(φ), V[3] = q ⊗ Exp(φ);
    # W[0..2] scratch of F P Fᵀ (indexed, never aliased)
    V[0, 0] = f_b[0][k] - x[10]
    V[0, 1] = f_b[1][k] - x[11]
    V[0, 2] = f_b[2][k] - x[12]
    V[1, 0] = (omega_b[0][k] - x[13]) * dt
    V[1, 1] = (omega_b[1][k] - x[14]) * dt
    V[1, 2] = (omega_b[2][k] - x[15]) * dt
    qexp_jr_into(V[1], V[2], M[3], M[4])  # Exp(φ) and J_r(φ) from one sine and cosine
    rotmat_into(V[2], M[7])  # E
    rotmat_into(x[6:10], M[6])  # R
    ins_blocks_into(M[6], M[7], V[0, 0], V[0, 1], V[0, 2], dt, M)
    half = 0.5 * dt * dt
    # P = F P Fᵀ + Q
    ins_fpft(P, W, dt, half, M)
    q_pp, q_pv, q_vv = kinematic_q(dt, fp)
    q_th = block_var(fp[FP_TH_STEP], fp[FP_TH_D2], dt)
    q_ba = block_var(fp[FP_BA_STEP], fp[FP_BA_D2], dt)
    q_bg = block_var(fp[FP_BG_STEP], fp[FP_BG_D2], dt)
    for i in range(3):
        P[i, i] += q_pp
        P[i, 3 + i] += q_pv
        P[3 + i, i] += q_pv
        P[3 + i, 3 + i] += q_vv
        P[6 + i, 6 + i] += q_th
        P[9 + i, 9 + i] += q_ba
        P[12 + i, 12 + i] += q_bg
    # nominal: p' = p + T v + ½T² a_w, v' = v + T a_w, q' = q ⊗ Exp(w T), a_w = R E (f − b_a) + g
    for i in range(3):
        aw = M[1, i, 0] * V[0, 0] + M[1, i, 1] * V[0, 1] + M[1, i, 2] * V[0, 2]
        aw -= fp[FP_GRAVITY] if i == 2 else 0.0
        x[i] = x[i] + dt * x[3 + i] + half * aw
        x[3 + i] = x[3 + i] + dt * aw
    qmul_into(x[6:10], V[2], V[3])
    n = math.sqrt(V[3, 0] ** 2 + V[3, 1] ** 2 + V[3, 2] ** 2 + V[3, 3] ** 2)
    for i in range(4):
        x[6 + i] = V[3, i] / n
    hold(x, P, omega_b, f_b, fp, W, M, V)


@njit_borrowing
def eskf_update(
    x: FloatArray,
    P: FloatArray,
    p_ws: FloatArray,
    q_ws: FloatArray,
    full: bool,
    r_diag: FloatArray,
    use_gate: bool,
    threshold: float,
    fp: FloatArray,
    W: FloatArray,
    M: FloatArray,
    V: FloatArray,
    nu: FloatArray,
) -> tuple[float, bool, bool]:
    """Correct with a sensor position (or pose), inject the error state and reset it.

    Args:
        x: Nominal state (16,), updated in place when accepted.
        P: Error covariance (15, 15), updated in place when accepted.
        p_ws: Measured sensor position [m], shape (3,).
        q_ws: Measured sensor orientation (x, y, z, w), read when ``full``.
        full: Whether the orientation is measured (6-dim residual).
        r_diag: Measurement variances [m², rad²], shape (≥ 3,) or (≥ 6,).
        use_gate: Whether ``threshold`` bounds the NIS.
        threshold: NIS bound.
        fp: Float parameters.
        W: Scratch.
        M: Scratch.
        V: Scratch.
        nu: Out: innovation ν = z ⊖ h(x) [m, rad], shape (≥ 6,).

    Returns:
        ``(nis, accepted, ok)``; ``ok`` is False when S is singular (nothing changed).
    """
    k = 6 if full else 3
    R, B, Rbs, K3 = M[1], M[0], M[2], M[4]
    p_bs, q_pred, q_err, dth = V[0], V[1], V[2], V[3]
    for i in range(3):
        p_bs[i] = fp[FP_P_BS + i]
    rotmat_into(x[6:10], R)
    skew_into(p_bs, K3)
    for i in range(3):
        for j in range(3):
            B[i, j] = -(R[i, 0] * K3[0, j] + R[i, 1] * K3[1, j] + R[i, 2] * K3[2, j])  # ∂h/∂δθ = −R [p_bs]×
        nu[i] = p_ws[i] - (x[i] + R[i, 0] * p_bs[0] + R[i, 1] * p_bs[1] + R[i, 2] * p_bs[2])
    Hc = W[7]  # H restricted to the columns of δp, δθ: rows [I, −R[p_bs]×] and [0, R_bsᵀ]
    for i in range(3):
        for j in range(3):
            Hc[i, j] = 1.0 if i == j else 0.0
            Hc[i, 3 + j] = B[i, j]
    if full:
        rotmat_into(fp[FP_Q_BS : FP_Q_BS + 4], Rbs)
        for i in range(3):
            for j in range(3):
                Hc[3 + i, j] = 0.0
                Hc[3 + i, 3 + j] = Rbs[j, i]
        qmul_into(x[6:10], fp[FP_Q_BS : FP_Q_BS + 4], q_pred)  # q̂_ws = q_wb ⊗ q_bs
        q_pred[0], q_pred[1], q_pred[2] = -q_pred[0], -q_pred[1], -q_pred[2]
        qmul_into(q_pred, q_ws, q_err)
        qlog_into(q_err, V[4])  # ν_θ = Log(q̂_wsᵀ ⊗ q_ws)
        for i in range(3):
            nu[3 + i] = V[4][i]
    S, SI, L, A, Kg, PHt, AHt = W[0], W[1], W[2], W[3], W[4], W[5], W[6]
    for r in range(15):  # P Hᵀ
        for m in range(k):
            s = 0.0
            for ll in range(6):
                s += P[r, _COLS[ll]] * Hc[m, ll]
            PHt[r, m] = s
    for m in range(k):  # S = H P Hᵀ + R
        for n in range(k):
            s = 0.0
            for ll in range(6):
                s += Hc[m, ll] * PHt[_COLS[ll], n]
            S[m, n] = s
        S[m, m] += r_diag[m]
    nis = nis_cholesky(nu, S, k, L, V[5])
    innovation_covariance_out(S, L, k, nis, nu)
    if use_gate and nis > threshold:
        return nis, False, True
    if not inverse_into(S, k, SI, L):
        return nis, False, False
    for r in range(15):  # K = P Hᵀ S⁻¹
        for n in range(k):
            s = 0.0
            for m in range(k):
                s += PHt[r, m] * SI[m, n]
            Kg[r, n] = s
    dx = V[6]
    for r in range(15):  # δx = K ν
        s = 0.0
        for m in range(k):
            s += Kg[r, m] * nu[m]
        dx[r] = s
    # P = (I − K H) P (I − K H)ᵀ + K R Kᵀ, with A = (I − K H) P = P − K (H P)
    HP = W[2]
    for m in range(k):
        for c in range(15):
            s = 0.0
            for ll in range(6):
                s += Hc[m, ll] * P[_COLS[ll], c]
            HP[m, c] = s
    for r in range(15):
        for c in range(15):
            s = 0.0
            for m in range(k):
                s += Kg[r, m] * HP[m, c]
            A[r, c] = P[r, c] - s
    for r in range(15):
        for m in range(k):
            s = 0.0
            for ll in range(6):
                s += A[r, _COLS[ll]] * Hc[m, ll]
            AHt[r, m] = s
    for r in range(15):
        for c in range(15):
            s = 0.0
            for m in range(k):
                s += Kg[r, m] * r_diag[m] * Kg[c, m] - AHt[r, m] * Kg[c, m]
            P[r, c] = A[r, c] + s
    # x = x̂ ⊞ δx: p, v, biases add; q = q ⊗ Exp(δθ), renormalised
    for i in range(6):
        x[i] += dx[i]
    for i in range(3):
        dth[i] = dx[6 + i]
    qexp_into(dth, q_pred)
    qmul_into(x[6:10], q_pred, q_err)
    q_norm = math.sqrt(q_err[0] ** 2 + q_err[1] ** 2 + q_err[2] ** 2 + q_err[3] ** 2)
    for i in range(4):
        x[6 + i] = q_err[i] / q_norm
    for i in range(6):
        x[10 + i] += dx[9 + i]
    # reset: P = G P Gᵀ with G = I except G_θθ = I − ½[δθ]×
    G = M[5]
    skew_into(dth, G)
    for i in range(3):
        for j in range(3):
            G[i, j] = (1.0 if i == j else 0.0) - 0.5 * G[i, j]
    T = W[0]
    for c in range(15):
        for i in range(3):
            T[i, c] = G[i, 0] * P[6, c] + G[i, 1] * P[7, c] + G[i, 2] * P[8, c]
    for c in range(15):
        for i in range(3):
            P[6 + i, c] = T[i, c]
    for r in range(15):
        for i in range(3):
            T[i, r] = P[r, 6] * G[i, 0] + P[r, 7] * G[i, 1] + P[r, 8] * G[i, 2]
    for r in range(15):
        for i in range(3):
            P[r, 6 + i] = T[i, r]
    hold(x, P, p_ws, q_ws, r_diag, fp, W, M, V, nu, R, B, Rbs, K3, p_bs, q_pred, q_err, dth)
    hold(S, SI, L, A, Kg, PHt, AHt, Hc, dx, HP, G, T)
    return nis, True, True
