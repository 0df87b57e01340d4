"""The INS on sigma points (``ukf-eskf``), compiled as :class:`estwork.filters.ukf_eskf.UkfEskf` runs it.

State space: nominal ``x = [p_wb(3), v_wb(3), q_ref(4), b_a(3), b_g(3)]`` (16) and the
covariance P (15×15) of the sigma-point state ``[p, v, θ, b_a, b_g]`` with
``q_wb = q_ref ⊗ Exp(θ)``.  The filterpy filter folds the mean θ into ``q_ref`` after
every predict and update, so between steps θ is zero and the nominal state with P is
all a snapshot needs.

The quaternion helpers repeat :mod:`estwork.conventions`' ``quat_*_single`` operation
for operation (canonicalised products, ``np.linalg.norm`` as a BLAS dot), since the
sigma-point weights magnify any difference in rounding.
"""

from __future__ import annotations

import math

import numpy as np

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
    FP_UKF_SCALE,
    STATUS_OK,
)
from estwork.fast.linalg import njit_owning, qmul_into, rotmat_into
from estwork.fast.sigma import (
    KY,
    NU,
    Q4,
    R33,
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

__all__ = ["ukf_eskf_predict", "ukf_eskf_update"]


@njit_owning
def _qmul(a: FloatArray, b: FloatArray, out: FloatArray) -> None:
    """``out = a ⊗ b`` with ``qw ≥ 0`` (``quat_multiply_single``); ``out`` may not alias a or b."""
    qmul_into(a, b, out)
    if out[3] < 0.0:
        for i in range(4):
            out[i] = -out[i]


@njit_owning
def _qconj(q: FloatArray, out: FloatArray) -> None:
    """``out = q⁻¹`` with ``qw ≥ 0`` (``quat_conjugate_single``)."""
    if q[3] < 0.0:
        out[0], out[1], out[2], out[3] = q[0], q[1], q[2], -q[3]
    else:
        out[0], out[1], out[2], out[3] = -q[0], -q[1], -q[2], q[3]


@njit_owning
def _qexp(p0: float, p1: float, p2: float, out: FloatArray) -> None:
    """``out = Exp(φ)`` with ``qw ≥ 0`` (``quat_exp_single``), φ [rad]."""
    angle = math.sqrt(p0**2 + p1**2 + p2**2)
    if angle < 1e-8:
        half = 0.5 - angle * angle / 48.0
        out[0] = p0 * half
        out[1] = p1 * half
        out[2] = p2 * half
        out[3] = 1.0 - angle * angle / 8.0
        return
    s = math.sin(angle / 2) / angle
    c = math.cos(angle / 2)
    if c < 0.0:
        s, c = -s, -c
    out[0] = p0 * s
    out[1] = p1 * s
    out[2] = p2 * s
    out[3] = c


@njit_owning
def _qlog(q: FloatArray, out: FloatArray, o: int) -> None:
    """``out[o:o+3] = Log(q)`` [rad], angle ≤ π (``quat_log_single``)."""
    x, y, z, w = q[0], q[1], q[2], q[3]
    if w < 0:
        x, y, z, w = -x, -y, -z, -w
    n = math.sqrt(x * x + y * y + z * z)
    if n < 1e-8:
        f = 1 - n * n / (3 * w * w)
        d = max(w, 1e-300)
        out[o] = 2 * x / d * f
        out[o + 1] = 2 * y / d * f
        out[o + 2] = 2 * z / d * f
        return
    k = 2.0 * math.atan2(n, w) / n
    out[o] = x * k
    out[o + 1] = y * k
    out[o + 2] = z * k


@njit_owning
def _normalize(q: FloatArray, out: FloatArray) -> None:
    """``out = q / np.linalg.norm(q)`` (the norm as numpy forms it, a BLAS dot)."""
    n = math.sqrt(np.dot(q, q))
    for i in range(4):
        out[i] = q[i] / n


@njit_owning
def _recenter(x: FloatArray, q_ref: FloatArray, xu: FloatArray, q4: FloatArray) -> None:
    """Nominal ``x`` from the sigma-point mean ``xu`` (15): ``q_ref ⊗ Exp(θ)``, normalised (``_recenter``)."""
    _qexp(xu[6], xu[7], xu[8], q4[6])
    _qmul(q_ref, q4[6], q4[7])
    _normalize(q4[7], q4[6])
    for i in range(6):
        x[i] = xu[i]
        x[10 + i] = xu[9 + i]
    for i in range(4):
        x[6 + i] = q4[6][i]


@njit_owning
def _chart_mean(x: FloatArray, xu: FloatArray) -> None:
    """The sigma-point state ``[p, v, θ = 0, b_a, b_g]`` (15) of the nominal ``x`` (16)."""
    for i in range(6):
        xu[i] = x[i]
        xu[9 + i] = x[10 + i]
    for i in range(6, 9):
        xu[i] = 0.0


@njit_owning
def ukf_eskf_predict(
    x: FloatArray,
    P: FloatArray,
    omega_b: FloatColumns,
    f_b: FloatColumns,
    k: int,
    dt: float,
    fp: FloatArray,
    packed: PackedWorkspace,
) -> int:
    """Every sigma point through the INS model over ``dt`` [s], θ' relative to the next reference.

    Args:
        x: Nominal state (16), updated in place.
        P: Covariance (15, 15), updated in place.
        omega_b: Gyro ω_wb_b [rad/s], columns (x, y, z) of shape (N,).
        f_b: Specific force [m/s²], columns (x, y, z) of shape (N,).
        k: The sample.
        dt: Step [s]; zero does nothing.
        fp: Float parameters.
        packed: Sigma-point workspace (n = 15).

    Returns:
        ``STATUS_OK``, or the status of a covariance without a square root.
    """
    ws = unpack(packed)
    if dt == 0.0:
        return STATUS_OK
    q4, v3 = ws[Q4], ws[V3]
    q_ref = x[6:10]
    # q_next = q̂ ⊗ Exp((ω − b_g) T) of the mean, q̂ = q_ref ⊗ Exp(0)
    _qexp(0.0, 0.0, 0.0, q4[0])
    _qmul(q_ref, q4[0], q4[1])
    _qexp((omega_b[0][k] - x[13]) * dt, (omega_b[1][k] - x[14]) * dt, (omega_b[2][k] - x[15]) * dt, q4[2])
    _qmul(q4[1], q4[2], q4[3])  # q_next
    _qconj(q4[3], q4[0])  # q_next⁻¹
    _chart_mean(x, ws[XM])
    status = sigma_points(ws[XM], P, fp[FP_UKF_SCALE], ws)
    if status != STATUS_OK:
        return status
    Rm, Em = ws[R33][0], ws[R33][1]
    a, aw, ae = v3[0], v3[1], v3[5]
    half = 0.5 * dt * dt
    g = -fp[FP_GRAVITY]
    for s in range(ws[SIG].shape[0]):
        sig = ws[SIG][s]
        _qexp(sig[6], sig[7], sig[8], q4[4])
        _qmul(q_ref, q4[4], q4[5])  # the point's attitude
        _qexp(
            (omega_b[0][k] - sig[12]) * dt,
            (omega_b[1][k] - sig[13]) * dt,
            (omega_b[2][k] - sig[14]) * dt,
            q4[6],
        )
        _qmul(q4[5], q4[6], q4[7])
        rotmat_into(q4[6], Em)
        for i in range(3):
            a[i] = f_b[i][k] - sig[9 + i]
        np.dot(Em, a, ae)  # f in the frame at the step's end, where the sample is taken
        rotmat_into(q4[5], Rm)
        np.dot(Rm, ae, aw)
        aw[0] = aw[0] + 0.0
        aw[1] = aw[1] + 0.0
        aw[2] = aw[2] + g
        for i in range(3):
            ws[SF][s, i] = sig[i] + dt * sig[3 + i] + half * aw[i]
            ws[SF][s, 3 + i] = sig[3 + i] + dt * aw[i]
        _normalize(q4[7], q4[4])  # the point's next attitude
        _qmul(q4[0], q4[4], q4[5])
        _qlog(q4[5], ws[SF][s], 6)  # θ' = Log(q_next⁻¹ ⊗ q')
        for i in range(9, 15):
            ws[SF][s, i] = sig[i]
    unscented_moments(ws, P)
    q_pp, q_pv, q_vv = kinematic_q(dt, fp)
    q_th = block_var(fp[FP_TH_STEP], fp[FP_TH_D2], dt)
    q_ba = block_var(fp[FP_BA_STEP], fp[FP_BA_D2], dt)
    q_bg = block_var(fp[FP_BG_STEP], fp[FP_BG_D2], dt)
    for i in range(3):  # P += Q (ins_Q)
        P[i, i] += q_pp
        P[i, 3 + i] += q_pv
        P[3 + i, i] += q_pv
        P[3 + i, 3 + i] += q_vv
        P[6 + i, 6 + i] += q_th
        P[9 + i, 9 + i] += q_ba
        P[12 + i, 12 + i] += q_bg
    _normalize(q4[3], q4[2])  # q_ref = q_next / |q_next|, then the mean θ folded in
    _recenter(x, q4[2], ws[XM], q4)
    return STATUS_OK


@njit_owning
def ukf_eskf_update(
    x: FloatArray,
    P: FloatArray,
    p_ws: FloatArray,
    q_ws: FloatArray,
    full: bool,
    r_diag: FloatArray,
    use_gate: bool,
    threshold: float,
    fp: FloatArray,
    packed: PackedWorkspace,
    w: FloatArray,
    nu: FloatArray,
) -> tuple[float, bool, int]:
    """Unscented update with a sensor position (or pose), then θ folded into ``q_ref``.

    The orientation residual is taken against ``q_ws_ref = q_ref ⊗ q_bs``: the measurement
    ``Log(q_ws_refᵀ ⊗ q_ws)`` and each point's ``Log(q_ws_refᵀ ⊗ q ⊗ q_bs)``.

    Args:
        x: Nominal state (16), updated in place when accepted.
        P: Covariance (15, 15), updated in place when accepted.
        p_ws: Measured sensor position [m], shape (3,).
        q_ws: Measured sensor orientation (x, y, z, w), read when ``full``.
        full: Whether the orientation is measured (the workspace's d is then 6).
        r_diag: Measurement variances [m², rad²], shape (≥ d,).
        use_gate: Whether ``threshold`` bounds the NIS.
        threshold: NIS bound.
        fp: Float parameters.
        packed: Sigma-point workspace (n = 15).
        w: Scratch, shape (≥ 6,).
        nu: Out: ν, diag S, log det S as :func:`estwork.fast.sigma.sigma_update` writes them.

    Returns:
        ``(nis, accepted, status)``.
    """
    ws = unpack(packed)
    q4, v3 = ws[Q4], ws[V3]
    _chart_mean(x, ws[XM])
    status = sigma_points(ws[XM], P, fp[FP_UKF_SCALE], ws)
    if status != STATUS_OK:
        return np.inf, False, status
    q_ref = x[6:10]
    p_bs, q_bs, p_rot = v3[2], q4[2], v3[3]
    for i in range(3):
        p_bs[i] = fp[FP_P_BS + i]
    for i in range(4):
        q_bs[i] = fp[FP_Q_BS + i]
    if full:
        _qmul(q_ref, q_bs, q4[0])  # q_ws_ref
        _qconj(q4[0], q4[1])
        _qmul(q4[1], q_ws, q4[3])
        _qlog(q4[3], ws[NU], 3)
    for i in range(3):
        ws[NU][i] = p_ws[i]
    Rm = ws[R33][0]
    for s in range(ws[SIG].shape[0]):
        sig = ws[SIG][s]
        _qexp(sig[6], sig[7], sig[8], q4[4])
        _qmul(q_ref, q4[4], q4[5])
        rotmat_into(q4[5], Rm)
        np.dot(Rm, p_bs, p_rot)
        for i in range(3):
            ws[SH][s, i] = sig[i] + p_rot[i]
        if full:
            _qmul(q4[5], q_bs, q4[6])
            _qmul(q4[1], q4[6], q4[7])
            _qlog(q4[7], ws[SH][s], 3)
    nis, accepted, status = sigma_update(ws[XM], P, r_diag, use_gate, threshold, ws, w, nu)
    if accepted:
        xu = ws[XM]
        for i in range(15):
            xu[i] = xu[i] + ws[KY][i]
        for i in range(4):
            q4[0][i] = q_ref[i]
        _recenter(x, q4[0], xu, q4)
    return nis, accepted, status
