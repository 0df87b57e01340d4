"""Analytic Jacobians against central differences."""

from __future__ import annotations

import numpy as np
import pytest

from estwork.conventions import quat_conjugate_single, quat_log_single, quat_multiply_single
from estwork.filters.eskf import inject_error
from estwork.filters.models import ins_F, ins_propagate, pose_H_ins, position_H_ins, seed_F, seed_propagate

EPS = 1e-6
G = np.array([0.0, 0.0, -9.81])


def _ins_state(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    return np.concatenate(
        [
            rng.normal(size=3),
            rng.normal(size=3),
            q / np.linalg.norm(q),
            rng.normal(0, 0.2, 3),
            rng.normal(0, 0.05, 3),
        ]
    )


def _ominus(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Error state a ⊖ b of two nominal INS states."""
    return np.concatenate(
        [
            a[0:6] - b[0:6],
            quat_log_single(quat_multiply_single(quat_conjugate_single(b[6:10]), a[6:10])),
            a[10:16] - b[10:16],
        ]
    )


@pytest.mark.parametrize(("n", "bias"), [(6, False), (9, True), (12, True)])
def test_seed_process_jacobian(n: int, bias: bool) -> None:
    rng = np.random.default_rng(n)
    x = rng.normal(size=n)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    from estwork.conventions import quat_to_rotmat_single

    R, f, dt = quat_to_rotmat_single(q), rng.normal(size=3), 0.013
    num = np.zeros((n, n))
    for i in range(n):
        d = np.zeros(n)
        d[i] = EPS
        num[:, i] = (
            seed_propagate(x + d, R, f, dt, G, bias=bias) - seed_propagate(x - d, R, f, dt, G, bias=bias)
        ) / (2 * EPS)
    np.testing.assert_allclose(seed_F(n, R, dt, bias=bias), num, atol=1e-8)


@pytest.mark.parametrize("seed", range(5))
def test_ins_error_state_jacobian(seed: int) -> None:
    rng = np.random.default_rng(seed)
    x = _ins_state(rng)
    w, f, dt = rng.normal(0, 1.0, 3), rng.normal([0, 0, 9.8], 1.0), 0.01
    nominal = ins_propagate(x, w, f, dt, G)
    num = np.zeros((15, 15))
    for i in range(15):
        d = np.zeros(15)
        d[i] = EPS
        plus = _ominus(ins_propagate(inject_error(x, d), w, f, dt, G), nominal)
        minus = _ominus(ins_propagate(inject_error(x, -d), w, f, dt, G), nominal)
        num[:, i] = (plus - minus) / (2 * EPS)
    np.testing.assert_allclose(ins_F(x, w, f, dt), num, atol=1e-6)


@pytest.mark.parametrize("seed", range(5))
def test_position_and_pose_measurement_jacobians(seed: int) -> None:
    rng = np.random.default_rng(10 + seed)
    x = _ins_state(rng)
    p_bs = rng.normal(0, 0.2, 3)
    q_bs = rng.normal(size=4)
    q_bs /= np.linalg.norm(q_bs)
    h0, H = position_H_ins(x, p_bs)
    p0, q0, H6 = pose_H_ins(x, p_bs, q_bs)
    num_p = np.zeros((3, 15))
    num_q = np.zeros((3, 15))
    for i in range(15):
        d = np.zeros(15)
        d[i] = EPS
        hp, _ = position_H_ins(inject_error(x, d), p_bs)
        hm, _ = position_H_ins(inject_error(x, -d), p_bs)
        num_p[:, i] = (hp - hm) / (2 * EPS)
        _, qp, _ = pose_H_ins(inject_error(x, d), p_bs, q_bs)
        _, qm, _ = pose_H_ins(inject_error(x, -d), p_bs, q_bs)
        num_q[:, i] = (
            quat_log_single(quat_multiply_single(quat_conjugate_single(q0), qp))
            - quat_log_single(quat_multiply_single(quat_conjugate_single(q0), qm))
        ) / (2 * EPS)
    np.testing.assert_allclose(H, num_p, atol=1e-8)
    np.testing.assert_allclose(H6[0:3], num_p, atol=1e-8)
    np.testing.assert_allclose(H6[3:6], num_q, atol=1e-7)
    np.testing.assert_allclose(p0, h0)


def test_lever_arm_measurement_jacobian_of_ekf_lever() -> None:
    from estwork.filters import ImuSample, Tuning, make_filter

    f = make_filter("ekf-lever", Tuning())
    rng = np.random.default_rng(4)
    x = rng.normal(size=12)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    f.initialize(x, np.eye(12), 0)
    f.predict(ImuSample(0, np.zeros(3), np.zeros(3), q))  # sets the attitude input
    _h0, H = f._h()  # type: ignore[attr-defined]
    num = np.zeros((3, 12))
    for i in range(12):
        d = np.zeros(12)
        d[i] = EPS
        f.initialize(x + d, np.eye(12), 0)
        hp, _ = f._h()  # type: ignore[attr-defined]
        f.initialize(x - d, np.eye(12), 0)
        hm, _ = f._h()  # type: ignore[attr-defined]
        num[:, i] = (hp - hm) / (2 * EPS)
    np.testing.assert_allclose(H, num, atol=1e-8)
