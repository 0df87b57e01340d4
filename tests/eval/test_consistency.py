"""NEES, NIS and whiteness: bands against scipy, values by hand, coverage on simulated samples."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from estwork.errors import DataError
from estwork.eval.consistency import (
    autocorrelation,
    block_nees_values,
    chi2_band,
    chi2_mean_band,
    innovation_whiteness,
    nees,
    nees_values,
    nis,
    normalized_innovations,
    state_nees,
)


def test_bands_are_scipys_two_sided_quantiles() -> None:
    assert chi2_band(3) == pytest.approx((chi2.ppf(0.025, 3), chi2.ppf(0.975, 3)))
    lo, hi = chi2_mean_band(3, 100)
    assert (lo, hi) == pytest.approx((chi2.ppf(0.025, 300) / 100, chi2.ppf(0.975, 300) / 100))
    assert lo < 3.0 < hi


def test_nees_values_by_hand_with_full_and_diagonal_covariances() -> None:
    e = np.array([[1.0, 2.0], [0.5, 0.0]])
    var = np.array([[1.0, 4.0], [0.25, 1.0]])
    np.testing.assert_allclose(nees_values(e, var), [2.0, 1.0])
    P = np.array([[[2.0, 1.0], [1.0, 2.0]], [[1.0, 0.0], [0.0, 1.0]]])
    np.testing.assert_allclose(nees_values(e, P), [float(e[0] @ np.linalg.solve(P[0], e[0])), 0.25])


def test_diagonal_nees_is_nan_where_a_variance_is_not_positive_or_a_value_not_finite() -> None:
    e = np.array([[1.0, 2.0], [1.0, 1.0], [1.0, 1.0], [np.nan, 1.0], [1.0, 1.0]])
    var = np.array([[1.0, 4.0], [0.0, 1.0], [-1.0, 1.0], [1.0, 1.0], [np.inf, 1.0]])
    v = nees_values(e, var)
    assert v[0] == pytest.approx(2.0) and np.isnan(v[1:]).all()


def test_block_nees_is_each_rows_own_solve_with_inf_for_a_singular_block() -> None:
    rng = np.random.default_rng(4)
    n, k = 10_000, 6  # more rows than one solve takes at once
    A = rng.normal(size=(n, k, k))
    P = A @ A.transpose(0, 2, 1) + 0.1 * np.eye(k)
    P[5_000, 0] = 0.0  # singular: a zero row and column
    P[5_000, :, 0] = 0.0
    P[7, 1, 2] = np.nan
    e = rng.normal(size=(n, k))
    e[9, 3] = np.nan
    v = block_nees_values(e, P)
    by_row = np.array([float(e[i] @ np.linalg.solve(P[i], e[i])) for i in range(n) if i not in (7, 9, 5_000)])
    np.testing.assert_allclose(np.delete(v, [7, 9, 5_000]), by_row, rtol=1e-12)
    assert v[5_000] == np.inf and np.isnan(v[7]) and np.isnan(v[9])


def test_nees_is_nan_where_the_covariance_is_not_positive_definite() -> None:
    e = np.ones((2, 2))
    P = np.array([np.eye(2), [[1.0, 2.0], [2.0, 1.0]]])
    v = nees_values(e, P)
    assert v[0] == pytest.approx(2.0) and np.isnan(v[1])
    assert nees(e, P, block="p").count == 1


def test_nees_of_a_consistent_estimator_is_inside_its_bands() -> None:
    rng = np.random.default_rng(1)
    n, k = 20_000, 3
    A = rng.normal(size=(n, k, k))
    P = A @ A.transpose(0, 2, 1) + 0.1 * np.eye(k)
    e = np.einsum("nij,nj->ni", np.linalg.cholesky(P), rng.normal(size=(n, k)))
    r = nees(e, P, block="p")
    assert r.dof == 3 and r.count == n
    assert r.mean_in_band
    assert r.fraction_in_band == pytest.approx(0.95, abs=0.01)
    d = r.as_dict()
    assert d["nees_p_mean"] == r.mean and d["nees_p_in_band_fraction"] == r.fraction_in_band
    over = nees(2.0 * e, P, block="p")
    assert not over.mean_in_band and over.fraction_in_band < 0.8


def test_nees_refuses_input_without_any_valid_sample() -> None:
    with pytest.raises(DataError, match="no sample"):
        nees(np.full((3, 2), np.nan), np.ones((3, 2)))
    with pytest.raises(ValueError, match="Covariances"):
        nees(np.ones((3, 2)), np.ones((3, 3)))


def test_nis_bands_follow_each_samples_dimension() -> None:
    rng = np.random.default_rng(2)
    dims = np.where(rng.random(10_000) < 0.5, 3, 6)
    values = rng.chisquare(dims)
    r = nis(values, dims)
    assert r.fraction_in_band == pytest.approx(0.95, abs=0.01)
    total = int(dims.sum())
    assert r.mean_band == pytest.approx((chi2.ppf(0.025, total) / 10_000, chi2.ppf(0.975, total) / 10_000))
    assert r.mean_in_band
    assert r.as_dict()["nis_in_band_fraction"] == r.fraction_in_band
    # by hand: 0.5 is inside χ²(3)'s band [0.216, 9.35] but outside χ²(6)'s [1.24, 14.4]
    assert nis(np.array([0.5, 0.5]), np.array([3, 6])).fraction_in_band == 0.5
    with pytest.raises(DataError, match="no finite"):
        nis(np.array([np.nan]), 3)


def test_normalized_innovations_whiten_with_the_innovation_covariance() -> None:
    S = np.array([[[4.0, 0.0], [0.0, 9.0]]])
    nu = np.array([[2.0, -3.0]])
    np.testing.assert_allclose(normalized_innovations(nu, S), [[1.0, -1.0]])
    np.testing.assert_allclose(normalized_innovations(nu, np.array([[4.0, 9.0]])), [[1.0, -1.0]])


def test_autocorrelation_by_hand() -> None:
    x = np.array([1.0, -1.0, 1.0, -1.0])
    # x̃ = x; Σx̃² = 4; lag 1: −3; lag 2: +2
    np.testing.assert_allclose(autocorrelation(x, 2), [-0.75, 0.5])
    with pytest.raises(DataError, match="constant"):
        autocorrelation(np.ones(5), 1)


def test_whiteness_accepts_white_noise_and_rejects_a_random_walk() -> None:
    rng = np.random.default_rng(3)
    white = innovation_whiteness(rng.normal(size=(2000, 3)), max_lag=20)
    assert white.band == pytest.approx(1.96 / np.sqrt(2000))
    assert white.rho.shape == (20, 3)
    assert white.fraction_in_band > 0.85
    walk = innovation_whiteness(np.cumsum(rng.normal(size=2000)), max_lag=20)
    assert walk.fraction_in_band == 0.0
    assert walk.as_dict()["innovation_acf_in_band_fraction"] == 0.0


def test_state_nees_per_block_and_full_from_a_run_frame() -> None:
    rng = np.random.default_rng(5)
    n = 5000
    p_true = rng.normal(size=(n, 3))
    sigma = np.array([0.1, 0.2, 0.3])
    frame = pd.DataFrame(p_true + rng.normal(size=(n, 3)) * sigma, columns=["px", "py", "pz"])
    for i, a in enumerate("xyz"):
        frame[f"var_p{a}"] = sigma[i] ** 2
    q_true = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    th = rng.normal(size=(n, 3)) * 0.01
    q_est = Rotation.from_rotvec(th).as_quat()
    frame[["qx", "qy", "qz", "qw"]] = q_est
    for a in "xyz":
        frame[f"var_th{a}"] = 1e-4
    frame["vx"] = 0.0  # velocity without variances: no block
    out = state_nees(frame, p_true_wb=p_true, q_true_wb=q_true, v_true_wb=np.zeros((n, 3)))
    assert set(out) == {"p", "th", "full"}
    assert out["p"].dof == 3 and out["full"].dof == 6
    assert out["p"].mean_in_band and out["th"].mean_in_band and out["full"].mean_in_band
    np.testing.assert_allclose(out["full"].values, out["p"].values + out["th"].values)


def test_integrated_time_of_white_and_of_ar1_series() -> None:
    from estwork.eval.consistency import integrated_time

    rng = np.random.default_rng(5)
    assert integrated_time(rng.normal(size=20_000)) == pytest.approx(1.0, abs=0.1)
    for rho in (0.5, 0.9, 0.98):  # AR(1): τ = (1 + ρ) / (1 − ρ)
        x = np.empty(200_000)
        x[0] = 0.0
        e = rng.normal(size=len(x))
        for k in range(1, len(x)):
            x[k] = rho * x[k - 1] + e[k]
        assert integrated_time(x) == pytest.approx((1 + rho) / (1 - rho), rel=0.15)
    assert integrated_time(np.ones(10)) == 1.0 and integrated_time(np.array([3.0])) == 1.0


def test_the_mean_band_of_a_correlated_nees_series_counts_its_effective_samples() -> None:
    """One run's errors drift slowly: its mean NEES is as uncertain as that of N/τ independent samples."""
    rng = np.random.default_rng(6)
    n, rho = 50_000, 0.95
    e = np.empty((n, 3))
    e[0] = rng.normal(size=3)
    w = rng.normal(size=(n, 3)) * np.sqrt(1 - rho**2)
    for k in range(1, n):
        e[k] = rho * e[k - 1] + w[k]  # unit variance per axis: NEES χ²(3) at every step, correlated
    r = nees(e, np.ones((n, 3)), block="p")
    tau = n / r.count_effective
    assert 20 < tau < 60  # χ² of an AR(1) with ρ: correlation ρ², τ ≈ (1 + ρ²) / (1 − ρ²) ≈ 20
    assert r.mean_band == pytest.approx(chi2_mean_band(3, r.count_effective))
    iid = chi2_mean_band(3, n)
    assert r.mean_band[0] < iid[0] and r.mean_band[1] > iid[1]  # wider than for independent samples
    assert r.as_dict()["nees_p_count_effective"] == r.count_effective
    # the band holds the means of such runs about 95 % of the time
    means, bands = [], []
    for seed in range(40):
        g = np.random.default_rng(100 + seed)
        x = np.empty((5_000, 3))
        x[0] = g.normal(size=3)
        ww = g.normal(size=(5_000, 3)) * np.sqrt(1 - rho**2)
        for k in range(1, 5_000):
            x[k] = rho * x[k - 1] + ww[k]
        res = nees(x, np.ones((5_000, 3)), block="p")
        means.append(res.mean_in_band)
        bands.append(chi2_mean_band(3, 5_000)[0] <= res.mean <= chi2_mean_band(3, 5_000)[1])
    assert np.mean(means) >= 0.85 and np.mean(bands) < 0.6
