"""Metrics against independent computations (evo for the ATE, scipy for the chi-square bands)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from estwork.eval import chi2_band, metrics, umeyama
from estwork.replay import Estimates


def _trajectory(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t_ns = 10**18 + np.arange(n, dtype=np.int64) * 5_000_000
    p = np.cumsum(rng.normal(0, 0.05, (n, 3)), axis=0)
    q = Rotation.from_rotvec(np.cumsum(rng.normal(0, 0.01, (n, 3)), axis=0)).as_quat()
    return t_ns, p, q


def test_ate_agrees_with_evo_ape_after_se3_alignment() -> None:
    from evo.core import metrics as evo_metrics
    from evo.core.trajectory import PoseTrajectory3D
    from evo.main_ape import ape

    t_ns, p, q = _trajectory(500, 1)
    rng = np.random.default_rng(2)
    R = Rotation.from_rotvec([0.1, -0.2, 0.3]).as_matrix()
    est_p = p @ R.T + np.array([1.0, -2.0, 0.5]) + rng.normal(0, 0.01, p.shape)
    states = pd.DataFrame(
        {"px": est_p[:, 0], "py": est_p[:, 1], "pz": est_p[:, 2], "vx": 0.0, "vy": 0.0, "vz": 0.0},
        index=pd.Index(t_ns, name="t_ns"),
    )
    truth = pd.DataFrame(
        {
            "px": p[:, 0],
            "py": p[:, 1],
            "pz": p[:, 2],
            "vx": 0.0,
            "vy": 0.0,
            "vz": 0.0,
            "qx": q[:, 0],
            "qy": q[:, 1],
            "qz": q[:, 2],
            "qw": q[:, 3],
        },
        index=pd.Index(t_ns, name="t_ns"),
    )
    empty = pd.DataFrame({"nis": [], "dim": [], "lag_ns": []})
    ours = metrics(Estimates(states, empty, {}), truth)["ate_m"]
    t_s = t_ns * 1e-9
    wxyz = q[:, [3, 0, 1, 2]]
    ref = PoseTrajectory3D(positions_xyz=p, orientations_quat_wxyz=wxyz, timestamps=t_s)
    est = PoseTrajectory3D(positions_xyz=est_p, orientations_quat_wxyz=wxyz, timestamps=t_s)
    result = ape(ref, est, evo_metrics.PoseRelation.translation_part, align=True, correct_scale=False)
    assert ours == pytest.approx(result.stats["rmse"], rel=1e-9)


def test_umeyama_recovers_a_known_similarity() -> None:
    _t, p, _q = _trajectory(200, 3)
    R = Rotation.from_rotvec([0.3, 0.2, -0.1]).as_matrix()
    dst = 1.7 * p @ R.T + np.array([0.5, 0.0, -1.0])
    R_est, t_est, s_est = umeyama(p, dst, scale=True)
    np.testing.assert_allclose(R_est, R, atol=1e-10)
    np.testing.assert_allclose(t_est, [0.5, 0.0, -1.0], atol=1e-10)
    assert s_est == pytest.approx(1.7)


def test_chi2_band_is_the_two_sided_95_percent_interval() -> None:
    lo, hi = chi2_band(6)
    assert lo == pytest.approx(chi2.ppf(0.025, 6)) and hi == pytest.approx(chi2.ppf(0.975, 6))
    samples = np.random.default_rng(4).chisquare(6, 200_000)
    assert np.mean((samples >= lo) & (samples <= hi)) == pytest.approx(0.95, abs=0.005)
