"""``nis_of``: νᵀS⁻¹ν against numpy's solve; inf for an indefinite S, NaN for a NaN one."""

from __future__ import annotations

import math

import numpy as np
import pytest

from estwork.filters import default_tuning, make_filter
from estwork.filters.base import Measurement, nis_of


@pytest.mark.parametrize("k", [1, 2, 3, 6, 9])
def test_nis_is_the_quadratic_form_of_the_inverse(k: int) -> None:
    rng = np.random.default_rng(k)
    for _ in range(50):
        A = rng.normal(size=(k, k))
        S = A @ A.T + 1e-3 * np.eye(k)
        nu = rng.normal(size=k)
        want = float(nu @ np.linalg.solve(S, nu))
        assert nis_of(nu, S) == pytest.approx(want, rel=1e-9)


def test_an_indefinite_S_gives_inf_and_a_nan_one_gives_nan() -> None:
    S = np.eye(3)
    S[0, 1] = S[1, 0] = 2.0  # eigenvalue −1
    assert nis_of(np.array([0.01, 0.01, 0.0]), S) == math.inf
    S = np.eye(3)
    S[2, 1] = S[1, 2] = np.nan
    assert math.isnan(nis_of(np.ones(3), S))


def test_the_ekfs_ungated_update_reports_an_indefinite_S_as_inf() -> None:
    filt = make_filter("ekf", default_tuning("ekf"))
    P = np.eye(9) * 1e-6
    P[0, 1] = P[1, 0] = 0.5  # not a covariance: S = P_pp + R is indefinite
    filt.initialize(np.zeros(9), P, 0)
    innovation = filt.update(Measurement(0, 0, np.array([0.01, 0.01, 0.0])))
    assert innovation.nis == math.inf
