"""``tune`` scores a gradient's points in one batched pass (``--backend fast``) or on Dask, unchanged."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from estwork.cli import main
from estwork.compare.executor import DaskPool
from estwork.fast import sweep
from estwork.filters.tuning import MeasurementTuning, ProcessTuning, Tuning
from estwork.io import Log, save
from estwork.sim.kinematic import SyntheticSpec, synthetic_log
from estwork.tune import Objective, TuneLog, fit
from tests.conftest import completed_on

NAMES = ("accel_noise", "position_std")
POINTS = [np.log([a, p]) for a, p in ((4e-3, 0.01), (1e-3, 0.03), (2e-2, 0.005), (4e-3, 0.02))]


@pytest.fixture(scope="module")
def short_log() -> Log:
    spec = SyntheticSpec(duration_s=4.0, imu_rate_hz=100.0, pose_rate_hz=20.0, pose_noise_std_m=0.01)
    return synthetic_log(spec, seed=4)


def _log(log: Log) -> TuneLog:
    tuning = Tuning(
        process=ProcessTuning(accel_noise_density_mps2_per_rthz=4e-3, accel_bias_rw_mps3_per_rthz=1e-4),
        measurement=MeasurementTuning(position_std_m=0.01, use_message_covariance=False),
        lever_arm_m=log.meta.p_bs or (),
    )
    return TuneLog("short", log, tuning)


def _objective(log: Log, backend: str, **kw: Any) -> Objective:
    return Objective([_log(log)], "ekf", "naive", NAMES, init="truth", backend=backend, **kw)


def test_a_group_of_points_runs_in_one_batched_pass_and_scores_as_single_replays(
    short_log: Log, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls: list[int] = []
    original = sweep.batch_logliks

    def counting(*args: Any, **kwargs: Any) -> list[float | None]:
        calls.append(len(args[3]))
        return original(*args, **kwargs)

    monkeypatch.setattr(sweep, "batch_logliks", counting)
    batched = _objective(short_log, "fast").evaluate_many(POINTS)
    assert calls == [len(POINTS)]
    reference = _objective(short_log, "filterpy")
    singles = [reference(theta) for theta in POINTS]
    np.testing.assert_allclose(batched, singles, rtol=1e-9)
    assert len(set(batched)) == len(POINTS)


def test_a_fit_with_the_fast_backend_follows_the_filterpy_fit(short_log: Log) -> None:
    theta0 = np.log([1.2e-2, 0.03])
    fast = fit(_objective(short_log, "fast"), theta0, max_iterations=4, profile=False)
    ref = fit(_objective(short_log, "filterpy"), theta0, max_iterations=4, profile=False)
    np.testing.assert_allclose(fast.theta, ref.theta, rtol=1e-6, atol=1e-6)
    assert fast.neg_loglik == pytest.approx(ref.neg_loglik, rel=1e-9)
    assert fast.neg_loglik < fast.neg_loglik0


def test_points_scored_on_a_dask_cluster_equal_the_local_ones(short_log: Log) -> None:
    distributed = pytest.importorskip("distributed")
    theta0 = np.log([1.2e-2, 0.03])
    local = _objective(short_log, "fast")
    local_fit = fit(local, theta0, max_iterations=3, profile=False)
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
        ) as cluster,
        DaskPool(cluster.scheduler_address, 1) as pool,
    ):
        assert pool.n_workers == 2
        remote = _objective(short_log, "fast", pool=pool)
        assert remote.evaluate_many(POINTS) == local.evaluate_many(POINTS)
        remote_fit = fit(_objective(short_log, "fast", pool=pool), theta0, max_iterations=3, profile=False)
        remote_tasks = completed_on(cluster, "evaluate_points")
    assert remote_tasks >= 2  # the points were scored on the cluster's workers
    np.testing.assert_array_equal(remote_fit.theta, local_fit.theta)
    assert remote_fit.neg_loglik == local_fit.neg_loglik


def test_tune_cli_runs_on_a_dask_scheduler_and_says_so(
    short_log: Log, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    distributed = pytest.importorskip("distributed")
    bag = save(short_log, tmp_path / "s.bag", format="ros1")
    out = tmp_path / "tuned"
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        code = main(
            ["tune", str(bag), "--filter", "ekf", "--oosm", "naive", "--params", "position_std",
             "--init", "truth", "--max-iterations", "1", "--lever-arm", "0.03,-0.07,0.1",
             "--backend", "fast", "--executor", "dask", "--scheduler", cluster.scheduler_address,
             "-o", str(out), "--quiet"]
        )  # fmt: skip
        remote_tasks = completed_on(cluster, "evaluate_points")
    assert code == 0, capsys.readouterr().err
    assert remote_tasks >= 1  # the tune scored its points on the cluster
    summary = json.loads((out / "fit.json").read_text())
    assert summary["executor"] == "dask" and summary["backend"] == "fast"
    assert math.isfinite(summary["fit"]["neg_loglik"])
