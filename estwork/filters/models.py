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

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from estwork.conventions import (
    Mat3f,
    Quatf,
    Vec3f,
    mat3_multiply_floats,
    quat_exp_floats,
    quat_exp_single,
    quat_multiply_floats,
    quat_multiply_single,
    quat_to_rotmat_floats,
    quat_to_rotmat_single,
    right_jacobian,
    right_jacobian_floats,
    skew,
)
from estwork.filters.tuning import ProcessTuning
from estwork.typing import FloatArray

__all__ = [
    "INS_F_BLOCKS",
    "block_index",
    "force_aligned_B_floats",
    "force_aligned_force_floats",
    "ins_F",
    "ins_F_floats",
    "ins_Q",
    "ins_propagate",
    "ins_step_into",
    "kinematic_Q",
    "pose_H_ins",
    "position_H_ins",
    "seed_F",
    "seed_bias_matrix",
    "seed_propagate",
]

I3 = np.eye(3)


def seed_bias_matrix(R_wb: FloatArray, f_b: FloatArray, *, force_aligned: bool) -> FloatArray:
    """``B`` in the seed model's ``a_w = R f − B b_a + g``, shape (3, 3).

    ``R_wb`` for an IMU orientation that is an attitude estimate (``imu_orientation =
    "attitude"``).  For a force-aligned orientation (a pseudo-AHRS that turns the measured
    specific force onto the true one: ``R f ∥ R_true f_true``) the accelerometer error shows
    only along the measured force, ``|f| − |f_true| ≈ f̂ᵀ b_a``, so ``B = (R f̂) f̂ᵀ`` with
    ``f̂ = f/|f|``; a constant body bias elsewhere would read as an acceleration error that
    turns with the force direction (with rotor drag, proportional to the velocity).  Zero
    for ``f = 0``.

    Args:
        R_wb: IMU attitude input, shape (3, 3).
        f_b: Specific force [m/s²], shape (3,).
        force_aligned: Whether the orientation is force aligned.
    """
    if not force_aligned:
        return R_wb
    n2 = float(f_b @ f_b)
    if n2 == 0.0:
        return np.zeros((3, 3))
    return np.outer(R_wb @ f_b, f_b) / n2


def force_aligned_force_floats(f_b: Sequence[float], b_a: Sequence[float]) -> tuple[float, float, float]:
    """``f − f̂ f̂ᵀ b_a`` on floats: the specific force less the bias along it (``f`` for ``f = 0``).

    Args:
        f_b: Specific force [m/s²], 3 values.
        b_a: Accelerometer bias [m/s²], 3 values.
    """
    f0, f1, f2 = f_b
    n2 = f0 * f0 + f1 * f1 + f2 * f2
    if n2 == 0.0:
        return f0, f1, f2
    k = (f0 * b_a[0] + f1 * b_a[1] + f2 * b_a[2]) / n2
    return f0 - k * f0, f1 - k * f1, f2 - k * f2


def force_aligned_B_floats(r: Sequence[float], f_b: Sequence[float]) -> Mat3f:
    """:func:`seed_bias_matrix` of a force-aligned orientation on floats: ``(R f) fᵀ / |f|²``.

    Args:
        r: ``R_wb`` row-major, 9 values.
        f_b: Specific force [m/s²], 3 values.

    Returns:
        ``B`` row-major, 9 values (zeros for ``f = 0``).
    """
    f0, f1, f2 = f_b
    n2 = f0 * f0 + f1 * f1 + f2 * f2
    if n2 == 0.0:
        return (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    w0 = (r[0] * f0 + r[1] * f1 + r[2] * f2) / n2
    w1 = (r[3] * f0 + r[4] * f1 + r[5] * f2) / n2
    w2 = (r[6] * f0 + r[7] * f1 + r[8] * f2) / n2
    return (w0 * f0, w0 * f1, w0 * f2, w1 * f0, w1 * f1, w1 * f2, w2 * f0, w2 * f1, w2 * f2)


def seed_propagate(
    x: FloatArray,
    R_wb: FloatArray,
    f_b: FloatArray,
    dt_s: float,
    g_w: FloatArray,
    *,
    bias: bool,
    force_aligned: bool = False,
) -> FloatArray:
    """The seed's model on ``x = [p, v, (b_a), (p_bs)]`` with the IMU attitude as input.

    Args:
        x: State, shape (6,), (9,) or (12,).
        R_wb: IMU attitude, shape (3, 3).
        f_b: Specific force [m/s²], shape (3,).
        dt_s: Step [s].
        g_w: Gravity [m/s²], shape (3,).
        bias: Whether x[6:9] is the accelerometer bias.
        force_aligned: The bias acts along the measured force only (:func:`seed_bias_matrix`).

    Returns:
        Propagated state, same shape.
    """
    if not bias:
        a = f_b
    elif force_aligned:
        a = np.array(force_aligned_force_floats(f_b.tolist(), x[6:9].tolist()))  # f − f̂ f̂ᵀ b_a
    else:
        a = f_b - x[6:9]
    a_w = R_wb @ a + g_w
    out = x.copy()
    out[0:3] = x[0:3] + dt_s * x[3:6] + 0.5 * dt_s * dt_s * a_w  # p' = p + T v + ½T²(R a + g)
    out[3:6] = x[3:6] + dt_s * a_w  # v' = v + T (R a + g)
    return out


def seed_F(
    n: int,
    R_wb: FloatArray,
    dt_s: float,
    *,
    bias: bool,
    f_b: FloatArray | None = None,
    force_aligned: bool = False,
) -> FloatArray:
    """Jacobian of :func:`seed_propagate`, shape (n, n) (``f_b`` needed when ``force_aligned``)."""
    F = np.eye(n)
    F[0:3, 3:6] = dt_s * I3
    if bias:
        if force_aligned and f_b is None:
            msg = "seed_F: a force-aligned orientation needs the specific force f_b"
            raise ValueError(msg)
        B = R_wb if f_b is None else seed_bias_matrix(R_wb, f_b, force_aligned=force_aligned)
        F[0:3, 6:9] = -0.5 * dt_s * dt_s * B
        F[3:6, 6:9] = -dt_s * B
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
    """Nominal INS state ``[p(3), v(3), q(4), b_a(3), b_g(3)]`` over one step, shape (16,).

    The sample stamped at the step's end covers the step (``q' = q ⊗ Exp((ω − b_g) dt)``), and
    its specific force is taken in the body frame of that stamp: ``a_w = R(q') (f − b_a) + g``
    with ``R(q') = R(q) Exp(φ)``, the frame a sensor reports its sample in.  (Rotating it by
    the step's start attitude ``R(q)`` pairs the sample with an attitude one period old: on a
    log that turns at ω that is a specific-force error of about ``|ω| dt |f|``, which a clock
    offset search reads as an offset of about one period.)
    """
    p, v, q, b_a, b_g = x_nom[0:3], x_nom[3:6], x_nom[6:10], x_nom[10:13], x_nom[13:16]
    dq = quat_exp_single((omega_b - b_g) * dt_s)
    a_w = quat_to_rotmat_single(q) @ (quat_to_rotmat_single(dq) @ (f_b - b_a)) + g_w
    out = x_nom.copy()
    out[0:3] = p + dt_s * v + 0.5 * dt_s * dt_s * a_w
    out[3:6] = v + dt_s * a_w
    q_new = quat_multiply_single(q, dq)
    out[6:10] = q_new / np.linalg.norm(q_new)
    return out


def ins_F(x_nom: FloatArray, omega_b: FloatArray, f_b: FloatArray, dt_s: float) -> FloatArray:
    """Error-state transition of :func:`ins_propagate` at the nominal state, shape (15, 15).

    With ``a = f − b_a``, ``w = ω − b_g``, ``φ = w dt``, ``E = Exp(φ)``, ``a' = E a`` (the
    specific force turned into the frame of the step's start) and ``G = R[a']× E J_r(φ)``:
    ``δp' = δp + dt δv − ½dt² R[a']×δθ − ½dt² R E δb_a + ½dt³ G δb_g``,
    ``δv' = δv − dt R[a']×δθ − dt R E δb_a + dt² G δb_g``,
    ``δθ' = Eᵀ δθ − J_r(φ) dt δb_g`` (``R Exp(δθ) E a = R a' − R[a']× δθ``, and
    ``Exp(φ − dt δb_g) ≈ E Exp(−J_r(φ) dt δb_g)``).
    """
    R = quat_to_rotmat_single(x_nom[6:10])
    a = f_b - x_nom[10:13]
    phi = (omega_b - x_nom[13:16]) * dt_s
    E = quat_to_rotmat_single(quat_exp_single(phi))
    Ra = R @ skew(E @ a)
    RE = R @ E
    G = Ra @ E @ right_jacobian(phi)
    F = np.eye(15)
    F[0:3, 3:6] = dt_s * I3
    F[0:3, 6:9] = -0.5 * dt_s * dt_s * Ra
    F[0:3, 9:12] = -0.5 * dt_s * dt_s * RE
    F[0:3, 12:15] = 0.5 * dt_s**3 * G
    F[3:6, 6:9] = -dt_s * Ra
    F[3:6, 9:12] = -dt_s * RE
    F[3:6, 12:15] = dt_s * dt_s * G
    F[6:9, 6:9] = E.T
    F[6:9, 12:15] = -right_jacobian(phi) * dt_s
    return F


def block_index(n: int, blocks: tuple[tuple[int, int], ...]) -> NDArray[np.intp]:
    """Flat indices of the 3×3 blocks at ``(row, col)`` of an (n, n) array, block after block, row-major."""
    flat = [(r + i) * n + c + j for r, c in blocks for i in range(3) for j in range(3)]
    return np.array(flat, dtype=np.intp)


INS_F_BLOCKS = block_index(15, ((0, 6), (0, 9), (3, 6), (3, 9), (6, 6), (6, 12), (0, 12), (3, 12)))
"""Where :func:`ins_F_floats` writes: δp←δθ, δp←δb_a, δv←δθ, δv←δb_a, δθ←δθ, δθ←δb_g, δp←δb_g, δv←δb_g."""

_INS_F_DT = np.array([3, 19, 35], dtype=np.intp)
"""The diagonal of F's δp←δv block (flat indices of the (15, 15) ``F``), ``dt·I``."""


def ins_F_floats(
    R_wb: Mat3f, a_b: Vec3f, phi: Vec3f, dq_phi: Quatf, dt_s: float, E_phi: Mat3f | None = None
) -> list[float]:
    """The attitude-dependent entries of :func:`ins_F`, as plain floats.

    Args:
        R_wb: Attitude at the step's start, row-major.
        a_b: Bias-corrected specific force ``f − b_a`` [m/s²].
        phi: Rotation over the step ``(ω − b_g)·dt`` [rad].
        dq_phi: ``Exp(phi)`` as a unit quaternion.
        dt_s: Step [s].
        E_phi: ``R(dq_phi)`` row-major, where the caller has it (computed here otherwise).

    Returns:
        72 floats, the blocks ``−½dt² R[a']×``, ``−½dt² R E``, ``−dt R[a']×``, ``−dt R E``,
        ``Eᵀ``, ``−dt J_r(φ)``, ``½dt³ G``, ``dt² G`` (:func:`ins_F`'s names) at the flat
        indices :data:`INS_F_BLOCKS` of the (15, 15) ``F`` (the rest of ``F`` is ``I`` with
        ``dt·I`` at δp←δv).
    """
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = R_wb
    e = quat_to_rotmat_floats(dq_phi) if E_phi is None else E_phi
    ax, ay, az = a_b
    x = e[0] * ax + e[1] * ay + e[2] * az  # a' = E a
    y = e[3] * ax + e[4] * ay + e[5] * az
    z = e[6] * ax + e[7] * ay + e[8] * az
    Ra = (  # R [a']×: row i is R_i × a'
        r1 * z - r2 * y,
        r2 * x - r0 * z,
        r0 * y - r1 * x,
        r4 * z - r5 * y,
        r5 * x - r3 * z,
        r3 * y - r4 * x,
        r7 * z - r8 * y,
        r8 * x - r6 * z,
        r6 * y - r7 * x,
    )
    RE = mat3_multiply_floats(R_wb, e)
    jr = right_jacobian_floats(phi)
    G = mat3_multiply_floats(mat3_multiply_floats(Ra, e), jr)
    c, d = -0.5 * dt_s * dt_s, -dt_s
    RaR = (*Ra, *RE)
    out = [c * v for v in RaR]
    out += [d * v for v in RaR]
    out += (e[0], e[3], e[6], e[1], e[4], e[7], e[2], e[5], e[8])  # Eᵀ
    out += [d * v for v in jr]
    g3, g2 = 0.5 * dt_s**3, dt_s * dt_s
    out += [g3 * v for v in G]
    out += [g2 * v for v in G]
    return out


def ins_step_into(
    x_nom: FloatArray,
    omega_b: FloatArray,
    f_b: FloatArray,
    dt_s: float,
    g_w: Vec3f,
    F: FloatArray,
) -> FloatArray:
    """:func:`ins_propagate` and :func:`ins_F` in one pass on Python floats.

    The INS step costs more in numpy calls on 3-vectors than in arithmetic, so it runs on
    the plain-float maps of :mod:`estwork.conventions` and :func:`ins_F_floats`; it agrees
    with the two reference functions to rounding (``tests/filters/test_models.py``).

    Args:
        x_nom: Nominal state ``[p, v, q, b_a, b_g]``, shape (16,).
        omega_b: Gyro sample [rad/s], shape (3,).
        f_b: Specific force [m/s²], shape (3,).
        dt_s: Step [s].
        g_w: Gravity [m/s²].
        F: A C-contiguous (15, 15) ``F`` whose constant entries are already those of
            :func:`ins_F` (identity diagonal, zeros); the entries that depend on the state and
            the step are written.

    Returns:
        The propagated nominal state, shape (16,).
    """
    px, py, pz, vx, vy, vz, qx, qy, qz, qw, bax, bay, baz, bgx, bgy, bgz = x_nom.tolist()
    wx, wy, wz = omega_b.tolist()
    fx, fy, fz = f_b.tolist()
    q: Quatf = (qx, qy, qz, qw)
    R = quat_to_rotmat_floats(q)
    a: Vec3f = (fx - bax, fy - bay, fz - baz)  # a = f − b_a
    h = 0.5 * dt_s * dt_s
    phi: Vec3f = ((wx - bgx) * dt_s, (wy - bgy) * dt_s, (wz - bgz) * dt_s)  # φ = (ω − b_g) dt
    dq = quat_exp_floats(phi)
    e = quat_to_rotmat_floats(dq)
    ex = e[0] * a[0] + e[1] * a[1] + e[2] * a[2]  # a' = Exp(φ) a: f in the frame at the step's end
    ey = e[3] * a[0] + e[4] * a[1] + e[5] * a[2]
    ez = e[6] * a[0] + e[7] * a[1] + e[8] * a[2]
    awx = R[0] * ex + R[1] * ey + R[2] * ez + g_w[0]  # a_w = R Exp(φ) a + g
    awy = R[3] * ex + R[4] * ey + R[5] * ez + g_w[1]
    awz = R[6] * ex + R[7] * ey + R[8] * ez + g_w[2]
    nx, ny, nz, nw = quat_multiply_floats(q, dq)  # q' = q ⊗ Exp(φ) with qw ≥ 0, normalised
    k = 1.0 / math.sqrt(nx * nx + ny * ny + nz * nz + nw * nw)
    if nw < 0.0:
        k = -k
    flat = F.ravel()  # a view of a contiguous F
    flat[INS_F_BLOCKS] = ins_F_floats(R, a, phi, dq, dt_s, e)
    flat[_INS_F_DT] = dt_s
    return np.array(
        [
            px + dt_s * vx + h * awx,
            py + dt_s * vy + h * awy,
            pz + dt_s * vz + h * awz,
            vx + dt_s * awx,
            vy + dt_s * awy,
            vz + dt_s * awz,
            nx * k,
            ny * k,
            nz * k,
            nw * k,
            bax,
            bay,
            baz,
            bgx,
            bgy,
            bgz,
        ]
    )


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
