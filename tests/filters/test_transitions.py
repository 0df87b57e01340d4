"""The block-structured INS ``P = F P Fᵀ`` against the dense product with :func:`ins_F`."""

from __future__ import annotations

import numpy as np
import pytest

from estwork.conventions import quat_exp_single, quat_to_rotmat_single, right_jacobian
from estwork.fast.linalg import qexp_jr_into
from estwork.filters.models import ins_F
from estwork.filters.transitions import ins_blocks_into, ins_fpft


@pytest.mark.parametrize("seed", range(6))
def test_the_block_product_equals_f_p_ft_with_the_dense_transition(seed: int) -> None:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=4)
    x_nom = np.concatenate([rng.normal(size=6), q / np.linalg.norm(q), rng.normal(0, 0.1, 6)])
    omega_b = rng.normal(0, 1.5, 3)
    f_b = rng.normal(0, 3.0, 3) + np.array([0.0, 0.0, 9.81])
    dt_s = float(rng.choice([0.0025, 0.005, 0.01, 0.05]))
    A = rng.normal(size=(15, 15))
    P = A @ A.T + np.eye(15)
    want = ins_F(x_nom, omega_b, f_b, dt_s) @ P @ ins_F(x_nom, omega_b, f_b, dt_s).T

    a = f_b - x_nom[10:13]
    phi = (omega_b - x_nom[13:16]) * dt_s
    B = np.zeros((8, 3, 3))
    B[3] = right_jacobian(phi)
    R = quat_to_rotmat_single(x_nom[6:10])
    E = quat_to_rotmat_single(quat_exp_single(phi))
    ins_blocks_into(R, E, a[0], a[1], a[2], dt_s, B)
    got = P.copy()
    ins_fpft(got, np.zeros((3, 16, 16)), dt_s, 0.5 * dt_s * dt_s, B)  # the smallest scratch it takes
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
    np.testing.assert_array_equal(got[9:, 9:], P[9:, 9:])  # F leaves the bias block
    np.testing.assert_array_equal(got[9:, :9], got[:9, 9:].T)


@pytest.mark.parametrize("scale", [1e-9, 3e-7, 1e-4, 1e-2, 0.5, 3.0])
def test_exp_and_the_right_jacobian_from_one_sine_and_cosine(scale: float) -> None:
    rng = np.random.default_rng(int(scale * 1e9) % 1000)
    phi = rng.normal(size=3) * scale
    q, J, K = np.zeros(4), np.zeros((3, 3)), np.zeros((3, 3))
    qexp_jr_into(phi, q, J, K)
    np.testing.assert_allclose(q, quat_exp_single(phi), rtol=0, atol=1e-15)
    np.testing.assert_allclose(J, right_jacobian(phi), rtol=0, atol=1e-15)
    # J_r maps a small increment: Exp(φ + δ) = Exp(φ) Exp(J_r δ) to first order
    d = 1e-7 * rng.normal(size=3)
    lhs = quat_to_rotmat_single(quat_exp_single(phi + d))
    rhs = quat_to_rotmat_single(quat_exp_single(phi)) @ quat_to_rotmat_single(quat_exp_single(J @ d))
    np.testing.assert_allclose(lhs, rhs, atol=1e-12)
