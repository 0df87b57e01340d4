"""The seed model on sigma points (``ukf``), compiled as :class:`estwork.filters.ukf.SeedUkf` runs it.

State space: ``x = [p_wb(3), v_wb(3), b_a(3)]``, covariance P (9×9), the IMU attitude
``R_wb`` as an input.  The sigma points are drawn from ``x``, ``P`` at every predict
and update (the filterpy filter keeps ``sigmas_f`` equal to them at all times), so
the loop's snapshots of ``x``, ``P`` and ``R_wb`` are all a rewind needs.
"""

from __future__ import annotations

import numpy as np

from estwork.fast.ekf import block_var, force_less_bias, kinematic_q
from estwork.fast.layout import (
    FP_BA_D2,
    FP_BA_STEP,
    FP_FORCE_ALIGNED,
    FP_GRAVITY,
    FP_P_BS,
    FP_UKF_SCALE,
    STATUS_OK,
)
from estwork.fast.linalg import njit_owning, rotmat_at_into
from estwork.fast.sigma import (
    KY,
    NU,
    SF,
    SH,
    SIG,
    V3,
    XM,
    PackedWorkspace,
    sigma_points,
    sigma_update,
    unpack,
    unscented_moments,
)
from estwork.typing import FloatArray, FloatColumns

__all__ = ["UKF_N", "ukf_predict", "ukf_update"]

UKF_N = 9
"""Size of the state and of the covariance."""


@njit_owning
def ukf_predict(
    x: FloatArray,
    P: FloatArray,
    R: FloatArray,
    q_wb: FloatColumns,
    f_b: FloatColumns,
    i: int,
    dt: float,
    fp: FloatArray,
    packed: PackedWorkspace,
) -> int:
    """Unscented transform of the seed model over ``dt`` [s] with IMU sample ``i`` held.

    Args:
        x: State (9,), updated in place.
        P: Covariance (9, 9), updated in place.
        R: Attitude input ``R_wb`` (3, 3): set from ``q_wb`` (also when ``dt`` is zero).
        q_wb: The IMU orientations, columns (x, y, z, w) of shape (N,).
        f_b: The specific forces [m/s²], columns (x, y, z) of shape (N,).
        i: The sample.
        dt: Step [s].
        fp: Float parameters.
        packed: Sigma-point workspace (n = 9).

    Returns:
        ``STATUS_OK``, or the status of a covariance without a square root.
    """
    ws = unpack(packed)
    rotmat_at_into(q_wb, i, R)
    if dt == 0.0:
        return STATUS_OK  # a sample at the current time only refreshes the attitude input
    status = sigma_points(x, P, fp[FP_UKF_SCALE], ws)
    if status != STATUS_OK:
        return status
    a, aw = ws[V3][0], ws[V3][1]
    half = 0.5 * dt * dt
    g = -fp[FP_GRAVITY]
    f = (f_b[0][i], f_b[1][i], f_b[2][i])
    aligned = fp[FP_FORCE_ALIGNED] != 0.0  # a = f − f̂ f̂ᵀ b_a (seed_propagate)
    for s in range(ws[SIG].shape[0]):  # fx: p' = p + T v + ½T² a_w, v' = v + T a_w, a_w = R (f − b_a) + g
        if aligned:
            a[0], a[1], a[2] = force_less_bias(f, (ws[SIG][s, 6], ws[SIG][s, 7], ws[SIG][s, 8]))
        else:
            for k in range(3):
                a[k] = f_b[k][i] - ws[SIG][s, 6 + k]
        np.dot(R, a, aw)
        aw[0] = aw[0] + 0.0
        aw[1] = aw[1] + 0.0
        aw[2] = aw[2] + g
        for k in range(3):
            ws[SF][s, k] = ws[SIG][s, k] + dt * ws[SIG][s, 3 + k] + half * aw[k]
            ws[SF][s, 3 + k] = ws[SIG][s, 3 + k] + dt * aw[k]
            ws[SF][s, 6 + k] = ws[SIG][s, 6 + k]
    unscented_moments(ws, P)
    for k in range(9):
        x[k] = ws[XM][k]
    q_pp, q_pv, q_vv = kinematic_q(dt, fp)
    q_bb = block_var(fp[FP_BA_STEP], fp[FP_BA_D2], dt)
    for k in range(3):  # P += Q (seed_Q)
        P[k, k] += q_pp
        P[k, 3 + k] += q_pv
        P[3 + k, k] += q_pv
        P[3 + k, 3 + k] += q_vv
        P[6 + k, 6 + k] += q_bb
    return STATUS_OK


@njit_owning
def ukf_update(
    x: FloatArray,
    P: FloatArray,
    R: FloatArray,
    p_ws: FloatArray,
    r_diag: FloatArray,
    use_gate: bool,
    threshold: float,
    fp: FloatArray,
    packed: PackedWorkspace,
    w: FloatArray,
    nu: FloatArray,
) -> tuple[float, bool, int]:
    """Unscented update with a measured sensor position, ``h(χ) = p_wb + R_wb p_bs``.

    Args:
        x: State (9,), updated in place when accepted.
        P: Covariance (9, 9), updated in place when accepted.
        R: Attitude input ``R_wb`` of the last predict (3, 3).
        p_ws: Measured sensor position [m], shape (3,).
        r_diag: Measurement variances [m²], shape (≥ 3,).
        use_gate: Whether ``threshold`` bounds the NIS.
        threshold: NIS bound.
        fp: Float parameters.
        packed: Sigma-point workspace (n = 9, d = 3).
        w: Scratch, shape (≥ 3,).
        nu: Out: ν, diag S, log det S as :func:`estwork.fast.sigma.sigma_update` writes them.

    Returns:
        ``(nis, accepted, status)``.
    """
    ws = unpack(packed)
    status = sigma_points(x, P, fp[FP_UKF_SCALE], ws)
    if status != STATUS_OK:
        return np.inf, False, status
    p_bs, r_p = ws[V3][2], ws[V3][3]
    for k in range(3):
        p_bs[k] = fp[FP_P_BS + k]
    np.dot(R, p_bs, r_p)
    for s in range(ws[SIG].shape[0]):
        for k in range(3):
            ws[SH][s, k] = ws[SIG][s, k] + r_p[k]
    for k in range(3):
        ws[NU][k] = p_ws[k]
    nis, accepted, status = sigma_update(x, P, r_diag, use_gate, threshold, ws, w, nu)
    if accepted:
        for k in range(9):
            x[k] = x[k] + ws[KY][k]
    return nis, accepted, status
