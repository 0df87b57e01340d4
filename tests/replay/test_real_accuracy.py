"""Accuracy on real EuRoC data (skipped without ../shared/real)."""

from __future__ import annotations

import json
import sys
import warnings
from dataclasses import replace
from importlib.resources import files
from pathlib import Path

import numpy as np
import pytest

from estwork.cli import main
from estwork.errors import DataWarning
from estwork.eval import metrics
from estwork.filters import load_tuning, make_filter
from estwork.io import Log, load, read_truth_file
from estwork.replay import replay
from estwork.sim.kinematic import poses_from_truth

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

pytestmark = [pytest.mark.real, pytest.mark.slow]
TUNING = Path(str(files("estwork") / "filters" / "tunings" / "euroc_adis16448.toml"))


def test_mh01_leica_eskf_reprocess_is_within_millimetres(real: Path, tmp_path: Path) -> None:
    out = tmp_path / "mh01"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DataWarning)
        code = main(
            [
                "replay",
                str(real / "euroc_MH_01_easy"),
                "--filter",
                "eskf",
                "--oosm",
                "reprocess",
                "--pose-time-offset",
                "-0.135",
                "--truth",
                str(real / "euroc_MH_01_easy/ov_data/euroc_mav/MH_01_easy.txt"),
                "--lever-arm",
                "0.0749,-0.0185,-0.1202",
                "--init",
                "truth",
                "--config",
                str(TUNING),
                "-o",
                str(out),
                "-q",
            ]
        )
    assert code == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["position_rmse_filtered_m"] < 0.008  # delay-compensated estimates
    assert m["position_rmse_m"] < 0.013  # online estimates, 0.135 s ahead of the last Leica fix
    assert m["updates_applied"] > 3000


def test_v101_delay_compensation_beats_naive_clearly(real: Path) -> None:
    base = load(real / "euroc_V1_01_easy")
    truth = read_truth_file(real / "euroc_V1_01_easy/ov_data/euroc_mav/V1_01_easy.csv")
    pose = poses_from_truth(
        truth, rate_hz=10.0, position_std_m=0.01, orientation_std_rad=0.01, delay_s=0.1, seed=1
    )
    log = Log(base.imu, pose, truth, base.meta)
    tuning = load_tuning(TUNING)
    tuning = replace(
        tuning, measurement=replace(tuning.measurement, position_std_m=0.01, orientation_std_rad=0.01)
    )
    rmse = {}
    for strategy in ("naive", "reprocess"):
        est = replay(log, make_filter("eskf", tuning), strategy, tuning, init="truth")
        rmse[strategy] = metrics(est, truth)["position_rmse_m"]
    assert rmse["reprocess"] < 0.025
    assert rmse["reprocess"] < 0.5 * rmse["naive"]


def test_mh01_strict_gate_without_clock_offset_recovers_instead_of_running_away(real: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DataWarning)
        log = load(
            real / "euroc_MH_01_easy", truth=real / "euroc_MH_01_easy/ov_data/euroc_mav/MH_01_easy.txt"
        )
    base = load_tuning(TUNING).with_lever_arm((0.0749, -0.0185, -0.1202))
    results = {}
    for label, gate in (
        ("releasing", replace(base.gate, enabled=True)),
        ("never releasing", replace(base.gate, enabled=True, max_rejections=10**9, max_gap_s=1e9)),
    ):
        tuning = replace(base, gate=gate)
        est = replay(log, make_filter("eskf", tuning), "reprocess", tuning, init="truth")
        results[label] = (metrics(est, log.truth), est.stats)
    m, stats = results["releasing"]
    assert stats["gate_readmissions"] > 0
    assert m["position_rmse_m"] < 0.5
    locked, _ = results["never releasing"]
    assert locked["position_rmse_m"] > 10 * m["position_rmse_m"]


def test_mh01_without_config_meets_10_mm_with_the_leica_stamp_jitter(real: Path, tmp_path: Path) -> None:
    mh01 = real / "euroc_MH_01_easy"
    out = tmp_path / "mh01_noconf"
    args = ["replay", str(mh01), "--filter", "eskf", "--oosm", "reprocess", "--pose-time-offset", "-0.135"]
    args += ["--truth", str(mh01 / "ov_data/euroc_mav/MH_01_easy.txt"), "--init", "truth"]
    args += ["--backend", "fast"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DataWarning)
        assert main([*args, "-o", str(out), "-q"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["position_rmse_m"] <= 0.010
    config = tomllib.loads((out / "config.toml").read_text())
    stamps_ns = np.loadtxt(mh01 / "mav0/leica0/data.csv", delimiter=",", usecols=0, dtype=np.int64)
    period_s = float(np.median(np.diff(stamps_ns))) * 1e-9
    assert config["tuning"]["measurement"]["stamp_jitter_s"] == pytest.approx(period_s / np.sqrt(12.0))
    assert config["provenance"]["measurement"]["stamp_jitter_s"].startswith("data:")
