"""ATE equals evo's APE for every alignment evo offers, RPE equals evo's RPE, to 1e-9."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from estwork.conventions import xyzw_to_wxyz
from estwork.eval.align import Alignment
from estwork.eval.trajectory import RpeUnit, ate, rpe

evo_metrics = pytest.importorskip("evo.core.metrics")
evo_trajectory = pytest.importorskip("evo.core.trajectory")


def _flight(n: int = 600, seed: int = 1) -> dict[str, np.ndarray]:
    """A wandering truth and an estimate in a rotated, shifted, scaled frame with noise and drift."""
    rng = np.random.default_rng(seed)
    t_ns = 10**18 + np.arange(n, dtype=np.int64) * 10_000_000
    p_true = np.cumsum(rng.normal(0, 0.05, (n, 3)) + np.array([0.02, 0.01, 0.0]), axis=0)
    rot_true = Rotation.from_rotvec(np.cumsum(rng.normal(0, 0.02, (n, 3)), axis=0))
    R = Rotation.from_rotvec([0.1, -0.2, 0.9])
    p_est = 1.3 * R.apply(p_true) + [1.0, -2.0, 0.5] + rng.normal(0, 0.02, (n, 3))
    rot_est = R * rot_true * Rotation.from_rotvec(rng.normal(0, 0.01, (n, 3)))
    return {
        "t_ns": t_ns,
        "p_true": p_true,
        "q_true": rot_true.as_quat(),
        "p_est": p_est,
        "q_est": rot_est.as_quat(),
    }


def _evo(t_ns: np.ndarray, p: np.ndarray, q_xyzw: np.ndarray) -> Any:
    return evo_trajectory.PoseTrajectory3D(
        positions_xyz=p, orientations_quat_wxyz=xyzw_to_wxyz(q_xyzw), timestamps=t_ns * 1e-9
    )


@pytest.mark.parametrize(
    ("alignment", "evo_align", "evo_scale"),
    [(Alignment.NONE, False, False), (Alignment.SE3, True, False), (Alignment.SIM3, True, True)],
    ids=["none", "se3", "sim3"],
)
def test_ate_equals_evos_ape_of_the_translation_part(
    alignment: Alignment, evo_align: bool, evo_scale: bool
) -> None:
    f = _flight()
    ref = _evo(f["t_ns"], f["p_true"], f["q_true"])
    est = _evo(f["t_ns"], f["p_est"], f["q_est"])
    if evo_align:
        est.align(ref, correct_scale=evo_scale)
    ape = evo_metrics.APE(evo_metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    ours = ate(f["p_est"], f["p_true"], alignment)
    np.testing.assert_allclose(ours.error_m, ape.error, rtol=0, atol=1e-9)
    for ours_stat, evo_stat in [("rmse", "rmse"), ("mean", "mean"), ("median", "median"), ("max", "max")]:
        assert getattr(ours.stats, ours_stat) == pytest.approx(
            ape.get_statistic(getattr(evo_metrics.StatisticsType, evo_stat)), abs=1e-9
        )


@pytest.mark.parametrize(
    ("delta", "unit", "evo_unit"),
    [
        (1, RpeUnit.FRAMES, "frames"),
        (25, RpeUnit.FRAMES, "frames"),
        (0.5, RpeUnit.METERS, "meters"),
        (2.0, RpeUnit.METERS, "meters"),
    ],
    ids=["1frame", "25frames", "0.5m", "2m"],
)
@pytest.mark.parametrize("relation", ["translation_part", "rotation_angle_deg"])
@pytest.mark.parametrize("all_pairs", [False, True], ids=["consecutive", "all_pairs"])
def test_rpe_equals_evos_rpe(
    delta: float, unit: RpeUnit, evo_unit: str, relation: str, all_pairs: bool
) -> None:
    f = _flight(seed=2)
    ref = _evo(f["t_ns"], f["p_true"], f["q_true"])
    est = _evo(f["t_ns"], f["p_est"], f["q_est"])
    metric = evo_metrics.RPE(
        getattr(evo_metrics.PoseRelation, relation),
        delta=delta,
        delta_unit=getattr(evo_metrics.Unit, evo_unit),
        all_pairs=all_pairs,
        pairs_from_reference=True,
    )
    metric.process_data((ref, est))
    ours = rpe(
        f["t_ns"],
        f["p_est"],
        f["q_est"],
        f["p_true"],
        f["q_true"],
        delta=delta,
        unit=unit,
        all_pairs=all_pairs,
    )
    np.testing.assert_array_equal(ours.pairs[:, 1], metric.delta_ids)
    got = ours.translation_error_m if relation == "translation_part" else ours.rotation_error_deg
    assert len(got) > 3
    np.testing.assert_allclose(got, metric.error, rtol=0, atol=1e-9)
