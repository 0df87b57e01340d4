"""Process and measurement models of the built-in filters, with analytic Jacobians.

Discrete IMU model over a step ``dt`` with the sample held constant (zero-order
hold), ``a_w = R_wb (f_b − b_a) + g_w``:

    p' = p + dt v + ½ dt² a_w
    v' = v + dt a_w
    q' = q ⊗ Exp((ω_b − b_g) dt)

Error state of the INS filters: ``δx = [δp, δv, δθ, δb_a, δb_g]`` with
``q = q̂ ⊗ Exp(δθ)`` (δθ in the body frame).  The pose sensor sits at ``p_bs``,
``q_bs`` in the body: ``p_ws = p_wb + R_wb p_bs``, ``q_ws = q_wb ⊗ q_bs``.
"""

from __future__ import annotations

import numpy as np

from estwork.conventions import (
    quat_exp_single,
    quat_multiply_single,
    quat_to_rotmat_single,
    right_jacobian,
    skew,
)
from estwork.filters.tuning import ProcessTuning
from estwork.typing import FloatArray

__all__ = [
    "ins_F",
    "ins_Q",
    "ins_propagate",
    "kinematic_Q",
    "pose_H_ins",
    "position_H_ins",
    "seed_F",
    "seed_propagate",
]

I3 = np.eye(3)


def seed_propagate(
    x: FloatArray,
    R_wb: FloatArray,
    f_b: FloatArray,
    dt_s: float,
    g_w: FloatArray,
    *,
    bias: bool,
) -> FloatArray:
    """The seed's model on ``x = [p, v, (b_a), (p_bs)]`` with the IMU attitude as input.

    Args:
        x: State, shape (6,), (9,) or (12,).
        R_wb: IMU attitude, shape (3, 3).
        f_b: Specific force [m/s²], shape (3,).
        dt_s: Step [s].
        g_w: Gravity [m/s²], shape (3,).
        bias: Whether x[6:9] is the accelerometer bias.

    Returns:
        Propagated state, same shape.
    """
    a = f_b - x[6:9] if bias else f_b
    a_w = R_wb @ a + g_w
    out = x.copy()
    out[0:3] = x[0:3] + dt_s * x[3:6] + 0.5 * dt_s * dt_s * a_w  # p' = p + T v + ½T²(R(a−b)+g)
    out[3:6] = x[3:6] + dt_s * a_w  # v' = v + T (R(a−b)+g)
    return out


def seed_F(n: int, R_wb: FloatArray, dt_s: float, *, bias: bool) -> FloatArray:
    """Jacobian of :func:`seed_propagate`, shape (n, n)."""
    F = np.eye(n)
    F[0:3, 3:6] = dt_s * I3
    if bias:
        F[0:3, 6:9] = -0.5 * dt_s * dt_s * R_wb
        F[3:6, 6:9] = -dt_s * R_wb
    return F


def kinematic_Q(dt_s: float, proc: ProcessTuning) -> FloatArray:
    """Position/velocity block of the process noise, shape (6, 6).

    White acceleration noise of density σ gives ``σ² [[dt³/3, dt²/2], [dt²/2, dt]]``
    per axis, unless per-step variances are set.
    """
    Q = np.zeros((6, 6))
    if proc.position_step_var_m2 is not None or proc.velocity_step_var_m2ps2 is not None:
        Q[0:3, 0:3] = (proc.position_step_var_m2 or 0.0) * I3
        Q[3:6, 3:6] = (proc.velocity_step_var_m2ps2 or 0.0) * I3
        return Q
    sigma = proc.accel_noise_density_mps2_per_rthz
    s2 = sigma * sigma  # a product, not **: a huge density gives inf (caught as divergence), no OverflowError
    Q[0:3, 0:3] = s2 * dt_s**3 / 3 * I3
    Q[0:3, 3:6] = Q[3:6, 0:3] = s2 * dt_s**2 / 2 * I3
    Q[3:6, 3:6] = s2 * dt_s * I3
    return Q


def _block_var(step: float | None, density: float, dt_s: float) -> float:
    return step if step is not None else density * density * dt_s


def seed_Q(n: int, dt_s: float, proc: ProcessTuning, *, bias: bool, lever: bool) -> FloatArray:
    """Process noise of the seed family, shape (n, n)."""
    Q = np.zeros((n, n))
    Q[0:6, 0:6] = kinematic_Q(dt_s, proc)
    k = 6
    if bias:
        Q[k : k + 3, k : k + 3] = (
            _block_var(proc.accel_bias_step_var_m2ps4, proc.accel_bias_rw_mps3_per_rthz, dt_s) * I3
        )
        k += 3
    if lever:
        Q[k : k + 3, k : k + 3] = (
            _block_var(proc.lever_arm_step_var_m2, proc.lever_arm_rw_m_per_rthz, dt_s) * I3
        )
    return Q


# --------------------------------------------------------------------------- INS (error state)


def ins_propagate(
    x_nom: FloatArray, omega_b: FloatArray, f_b: FloatArray, dt_s: float, g_w: FloatArray
) -> FloatArray:
    """Nominal INS state ``[p(3), v(3), q(4), b_a(3), b_g(3)]`` over one step, shape (16,)."""
    p, v, q, b_a, b_g = x_nom[0:3], x_nom[3:6], x_nom[6:10], x_nom[10:13], x_nom[13:16]
    a_w = quat_to_rotmat_single(q) @ (f_b - b_a) + g_w
    out = x_nom.copy()
    out[0:3] = p + dt_s * v + 0.5 * dt_s * dt_s * a_w
    out[3:6] = v + dt_s * a_w
    q_new = quat_multiply_single(q, quat_exp_single((omega_b - b_g) * dt_s))
    out[6:10] = q_new / np.linalg.norm(q_new)
    return out


def ins_F(x_nom: FloatArray, omega_b: FloatArray, f_b: FloatArray, dt_s: float) -> FloatArray:
    """Error-state transition of :func:`ins_propagate` at the nominal state, shape (15, 15).

    ``δp' = δp + dt δv − ½dt² R[a]×δθ − ½dt² R δb_a``,
    ``δv' = δv − dt R[a]×δθ − dt R δb_a``,
    ``δθ' = Exp(w dt)ᵀ δθ − J_r(w dt) dt δb_g``, with ``a = f − b_a``, ``w = ω − b_g``.
    """
    R = quat_to_rotmat_single(x_nom[6:10])
    a = f_b - x_nom[10:13]
    phi = (omega_b - x_nom[13:16]) * dt_s
    Ra = R @ skew(a)
    F = np.eye(15)
    F[0:3, 3:6] = dt_s * I3
    F[0:3, 6:9] = -0.5 * dt_s * dt_s * Ra
    F[0:3, 9:12] = -0.5 * dt_s * dt_s * R
    F[3:6, 6:9] = -dt_s * Ra
    F[3:6, 9:12] = -dt_s * R
    F[6:9, 6:9] = quat_to_rotmat_single(quat_exp_single(phi)).T
    F[6:9, 12:15] = -right_jacobian(phi) * dt_s
    return F


def ins_Q(dt_s: float, proc: ProcessTuning) -> FloatArray:
    """Error-state process noise per step, shape (15, 15)."""
    Q = np.zeros((15, 15))
    Q[0:6, 0:6] = kinematic_Q(dt_s, proc)
    Q[6:9, 6:9] = _block_var(proc.attitude_step_var_rad2, proc.gyro_noise_density_radps_per_rthz, dt_s) * I3
    Q[9:12, 9:12] = _block_var(proc.accel_bias_step_var_m2ps4, proc.accel_bias_rw_mps3_per_rthz, dt_s) * I3
    Q[12:15, 12:15] = (
        _block_var(proc.gyro_bias_step_var_rad2ps2, proc.gyro_bias_rw_radps2_per_rthz, dt_s) * I3
    )
    return Q


def position_H_ins(x_nom: FloatArray, p_bs: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Predicted sensor position and its error-state Jacobian.

    ``h = p + R p_bs``; ``∂h/∂δp = I``, ``∂h/∂δθ = −R [p_bs]×``.

    Returns:
        ``(h of shape (3,), H of shape (3, 15))``.
    """
    R = quat_to_rotmat_single(x_nom[6:10])
    H = np.zeros((3, 15))
    H[:, 0:3] = I3
    H[:, 6:9] = -R @ skew(p_bs)
    return x_nom[0:3] + R @ p_bs, H


def pose_H_ins(
    x_nom: FloatArray, p_bs: FloatArray, q_bs: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Predicted sensor pose and the Jacobian of ``[p_ws; δθ_s]``.

    The orientation residual is ``Log(q̂_wsᵀ ⊗ q_ws)`` in the sensor frame, whose
    Jacobian with respect to ``δθ`` is ``R_bsᵀ``.

    Returns:
        ``(p_ws of shape (3,), q_ws of shape (4,), H of shape (6, 15))``.
    """
    h_p, H_p = position_H_ins(x_nom, p_bs)
    H = np.zeros((6, 15))
    H[0:3] = H_p
    H[3:6, 6:9] = quat_to_rotmat_single(q_bs).T
    return h_p, quat_multiply_single(x_nom[6:10], q_bs), H
