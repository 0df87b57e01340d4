"""The seed EKF (``ekf``) as compiled block-structured steps.

State space: ``x = [p_wb(3), v_wb(3), b_a(3)]``; the attitude ``R_wb`` is an input, taken
from the IMU's orientation output of the sample that ends the step (``aux``, 3×3).  Same
equations as :class:`estwork.filters.ekf.SeedEkf` (``seed_propagate``, ``seed_F``,
``seed_Q`` and filterpy's ``ExtendedKalmanFilter.update``), written on the blocks of

    F = [[I, T I, -½T² R], [0, I, -T R], [0, 0, I]],    H = [I, 0, 0],

so that no product touches an identity or zero block.  ``W`` (≥ 5, 16, 16) and
``V`` (≥ 1, 16) are scratch.
"""

from __future__ import annotations

import math

from numba import njit

from estwork.fast.layout import (
    FP_BA_D2,
    FP_BA_STEP,
    FP_FORCE_ALIGNED,
    FP_GRAVITY,
    FP_KIN_STEP,
    FP_P_BS,
    FP_Q_PP,
    FP_Q_VV,
    FP_S2_ACC,
)
from estwork.fast.linalg import (
    hold,
    innovation_covariance_out,
    inverse_into,
    nis_cholesky,
    njit_borrowing,
    rotmat_at_into,
)
from estwork.filters.models import force_aligned_B_floats, force_aligned_force_floats
from estwork.filters.transitions import seed_fpft
from estwork.typing import FloatArray, FloatColumns

__all__ = ["EKF_NX", "ekf_carry_correction", "ekf_predict", "ekf_update"]

EKF_NX = 9
"""Size of the state and of the covariance."""

# the force-aligned bias model's plain-float helpers (the filterpy path's), compiled as they are
force_less_bias = njit(cache=True)(force_aligned_force_floats)
_bias_matrix = njit(cache=True)(force_aligned_B_floats)


@njit(cache=True, forceinline=True, error_model="numpy")
def kinematic_q(dt: float, fp: FloatArray) -> tuple[float, float, float]:
    """``(Q_pp, Q_pv, Q_vv)`` per axis, as :func:`estwork.filters.models.kinematic_Q`."""
    if fp[FP_KIN_STEP] != 0.0:
        return fp[FP_Q_PP], 0.0, fp[FP_Q_VV]
    s2 = fp[FP_S2_ACC]
    return s2 * dt**3 / 3, s2 * dt**2 / 2, s2 * dt


@njit(cache=True, forceinline=True, error_model="numpy")
def block_var(step: float, d2: float, dt: float) -> float:
    """Per-step variance of a random-walk block: the step value, else ``density² dt``."""
    return d2 * dt if math.isnan(step) else step


@njit(cache=True, forceinline=True, error_model="numpy")
def ekf_predict(
    x: FloatArray,
    P: FloatArray,
    R: FloatArray,
    q_wb: FloatColumns,
    f_b: FloatColumns,
    i: int,
    dt: float,
    fp: FloatArray,
    W: FloatArray,
) -> None:
    """Propagate ``x``, ``P`` over ``dt`` [s] with IMU sample ``i`` held constant.

    Args:
        x: State, shape (9,), updated in place.
        P: Covariance, shape (9, 9), updated in place.
        R: Attitude input ``R_wb`` (3, 3): set from ``q_wb`` (also when ``dt`` is zero).
        q_wb: The IMU orientations, columns (x, y, z, w) of shape (N,).
        f_b: The specific forces [m/s²], columns (x, y, z) of shape (N,).
        i: The sample (index into the columns of ``q_wb`` and ``f_b``).
        dt: Step [s].
        fp: Float parameters (:mod:`estwork.fast.layout`).
        W: Scratch.
    """
    rotmat_at_into(q_wb, i, R)
    if dt == 0.0:
        return  # a sample at the current time only refreshes the attitude input
    # B of a_w = R f − B b_a + g (seed_bias_matrix): R, or (R f̂) f̂ᵀ in W[7]'s 3×3 corner when the
    # bias acts along the measured force only
    f = (f_b[0][i], f_b[1][i], f_b[2][i])
    if fp[FP_FORCE_ALIGNED] != 0.0:
        a0, a1, a2 = force_less_bias(f, (x[6], x[7], x[8]))
        r = (R[0, 0], R[0, 1], R[0, 2], R[1, 0], R[1, 1], R[1, 2], R[2, 0], R[2, 1], R[2, 2])
        b = _bias_matrix(r, f)
        B = W[7]
        for k in range(3):
            B[k, 0], B[k, 1], B[k, 2] = b[3 * k], b[3 * k + 1], b[3 * k + 2]
    else:
        a0, a1, a2 = f[0] - x[6], f[1] - x[7], f[2] - x[8]
        B = R
    aw0 = R[0, 0] * a0 + R[0, 1] * a1 + R[0, 2] * a2
    aw1 = R[1, 0] * a0 + R[1, 1] * a1 + R[1, 2] * a2
    aw2 = R[2, 0] * a0 + R[2, 1] * a1 + R[2, 2] * a2 - fp[FP_GRAVITY]
    half = 0.5 * dt * dt
    # p' = p + T v + ½T² (R (f − b_a) + g);  v' = v + T (R (f − b_a) + g)
    x[0] = x[0] + dt * x[3] + half * aw0
    x[1] = x[1] + dt * x[4] + half * aw1
    x[2] = x[2] + dt * x[5] + half * aw2
    x[3] = x[3] + dt * aw0
    x[4] = x[4] + dt * aw1
    x[5] = x[5] + dt * aw2
    seed_fpft(P, 9, dt, half, B, W[0])  # P = F P Fᵀ (+ Q below): C = −½T² B, D = −T B its only blocks
    q_pp, q_pv, q_vv = kinematic_q(dt, fp)
    q_bb = block_var(fp[FP_BA_STEP], fp[FP_BA_D2], dt)
    for a in range(3):
        P[a, a] += q_pp
        P[a, 3 + a] += q_pv
        P[3 + a, a] += q_pv
        P[3 + a, 3 + a] += q_vv
        P[6 + a, 6 + a] += q_bb
    hold(x, P, R, q_wb, f_b, fp, W, B)


@njit(cache=True, forceinline=True, error_model="numpy")
def ekf_carry_correction(dx: FloatArray, Y: FloatArray, R: FloatArray, dt: float) -> None:
    """Carry a correction through one predict step: ``δx ← F δx``, ``Y ← F Y``.

    The seed model is affine in the state and its ``F`` (and ``Q``) depend on the attitude
    input and the step only, so two runs through the same steps that differ by
    ``(δx, −Y Yᵀ)`` before a step differ by ``(F δx, −(F Y)(F Y)ᵀ)`` after it.  Here
    ``F = [[I, T I, −½T² R], [0, I, −T R], [0, 0, I]]``, applied on its blocks.

    Args:
        dx: State difference, shape (≥ 9,), updated in place.
        Y: Factor of the covariance difference, shape (≥ 9, ≥ 3), columns 0..2 updated in place.
        R: Attitude input ``R_wb`` of the step, shape (3, 3).
        dt: Step [s].
    """
    half = 0.5 * dt * dt
    for c in range(3):
        y0, y1, y2 = Y[6, c], Y[7, c], Y[8, c]
        for r in range(3):
            rb = R[r, 0] * y0 + R[r, 1] * y1 + R[r, 2] * y2
            Y[r, c] = Y[r, c] + dt * Y[3 + r, c] - half * rb
            Y[3 + r, c] = Y[3 + r, c] - dt * rb
    b0, b1, b2 = dx[6], dx[7], dx[8]
    for r in range(3):
        rb = R[r, 0] * b0 + R[r, 1] * b1 + R[r, 2] * b2
        dx[r] = dx[r] + dt * dx[3 + r] - half * rb
        dx[3 + r] = dx[3 + r] - dt * rb
    hold(dx, Y, R)


@njit_borrowing
def ekf_update(
    x: FloatArray,
    P: FloatArray,
    R: FloatArray,
    p_ws: FloatArray,
    r_diag: FloatArray,
    use_gate: bool,
    threshold: float,
    fp: FloatArray,
    W: FloatArray,
    V: FloatArray,
    nu: FloatArray,
    covariance: bool = True,
) -> tuple[float, bool, bool]:
    """Correct with a measured sensor position ``z = p_wb + R_wb p_bs``.

    Args:
        x: State (9,), updated in place when accepted.
        P: Covariance (9, 9), updated in place when accepted.
        R: Attitude input ``R_wb`` of the last predict (3, 3).
        p_ws: Measured sensor position [m], shape (3,).
        r_diag: Measurement variances [m²], shape (≥ 3,).
        use_gate: Whether ``threshold`` bounds the NIS.
        threshold: NIS bound.
        fp: Float parameters.
        W: Scratch.
        V: Scratch.
        nu: Out: innovation ν = z − h(x) [m] in ``nu[:3]``, diag S in ``nu[6:9]``, log det S in
            ``nu[12]``, shape (13,).
        covariance: False: the state only; ``P`` is read in its first three columns and left
            as it was (the caller accounts for ``K S Kᵀ``, with S in ``W[0]``, K (9, 3) in ``W[4]``).

    Returns:
        ``(nis, accepted, ok)``; ``ok`` is False when S is singular (nothing changed).
    """
    for a in range(3):
        nu[a] = p_ws[a] - (
            x[a] + R[a, 0] * fp[FP_P_BS] + R[a, 1] * fp[FP_P_BS + 1] + R[a, 2] * fp[FP_P_BS + 2]
        )
    S, SI, L, A = W[0], W[1], W[2], W[3]
    for a in range(3):
        for b in range(3):
            S[a, b] = P[a, b]  # S = H P Hᵀ + R
        S[a, a] += r_diag[a]
    nis = nis_cholesky(nu, S, 3, L, V[0])
    innovation_covariance_out(S, L, 3, nis, nu)
    if use_gate and nis > threshold:
        return nis, False, True
    if not inverse_into(S, 3, SI, L):
        return nis, False, False
    K = W[4]  # (9, 3): K = P Hᵀ S⁻¹ = P[:, :3] S⁻¹
    for r in range(9):
        for b in range(3):
            K[r, b] = P[r, 0] * SI[0, b] + P[r, 1] * SI[1, b] + P[r, 2] * SI[2, b]
    for r in range(9):
        x[r] += K[r, 0] * nu[0] + K[r, 1] * nu[1] + K[r, 2] * nu[2]  # x = x + K ν
    if not covariance:
        return nis, True, True
    # P = (I − K H) P (I − K H)ᵀ + K R Kᵀ; A = (I − K H) P = P − K P[:3, :]
    for r in range(9):
        for c in range(9):
            A[r, c] = P[r, c] - (K[r, 0] * P[0, c] + K[r, 1] * P[1, c] + K[r, 2] * P[2, c])
    for r in range(9):
        for c in range(9):
            ahk = A[r, 0] * K[c, 0] + A[r, 1] * K[c, 1] + A[r, 2] * K[c, 2]
            krk = (
                K[r, 0] * r_diag[0] * K[c, 0] + K[r, 1] * r_diag[1] * K[c, 1] + K[r, 2] * r_diag[2] * K[c, 2]
            )
            P[r, c] = A[r, c] - ahk + krk
    hold(x, P, R, p_ws, r_diag, fp, W, V, nu, S, SI, L, A, K)
    return nis, True, True
