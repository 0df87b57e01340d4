"""The INS step on scalars against the reference model functions."""

from __future__ import annotations

import numpy as np
import pytest

from estwork.conventions import gravity_w
from estwork.filters.models import ins_F, ins_propagate, ins_step_into

G_W = gravity_w(9.81)


@pytest.mark.parametrize("omega_scale", [0.0, 1e-9, 1e-7, 1e-3, 1.0, 30.0])
def test_scalar_step_equals_ins_propagate_and_ins_F(omega_scale: float) -> None:
    rng = np.random.default_rng(7)
    for _ in range(50):
        x = rng.normal(size=16)
        x[6:10] /= np.linalg.norm(x[6:10])
        x[13:16] *= omega_scale * 0.1
        omega = rng.normal(size=3) * omega_scale
        f_b = rng.normal(size=3) * 5.0
        dt_s = float(10 ** rng.uniform(-4, -1))
        F = np.eye(15)
        x_next = ins_step_into(x, omega, f_b, dt_s, G_W, F)
        np.testing.assert_allclose(x_next, ins_propagate(x, omega, f_b, dt_s, G_W), rtol=0, atol=1e-14)
        assert x_next[9] >= 0.0 and abs(np.linalg.norm(x_next[6:10]) - 1.0) < 1e-15
        np.testing.assert_allclose(F, ins_F(x, omega, f_b, dt_s), rtol=0, atol=1e-14)


def test_scalar_step_rewrites_every_state_dependent_entry() -> None:
    """A second step over the F of the first leaves nothing of the first behind."""
    rng = np.random.default_rng(3)
    F = np.eye(15)
    x = np.r_[rng.normal(size=6), 0.0, 0.0, 0.0, 1.0, rng.normal(size=6) * 0.01]
    ins_step_into(x, np.array([3.0, -2.0, 1.0]), np.array([1.0, 2.0, 9.0]), 0.05, G_W, F)
    omega, f_b = np.array([0.1, 0.2, -0.3]), np.array([0.5, -0.1, 9.7])
    ins_step_into(x, omega, f_b, 0.005, G_W, F)
    np.testing.assert_allclose(F, ins_F(x, omega, f_b, 0.005), rtol=0, atol=1e-15)
