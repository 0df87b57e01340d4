"""The clock-offset search finds a known offset on a simulated flight, and the likelihood is the formula."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from estwork.eval.likelihood import innovation_loglik
from estwork.eval.time_offset import OffsetSearch, estimate_pose_time_offset, motion_window, shift_pose_stamps
from estwork.filters import default_tuning
from estwork.io import Log
from estwork.sim.kinematic import SyntheticSpec, synthetic_log


@pytest.fixture(scope="module")
def fast_flight() -> Log:
    """8 s of a fast circle (2 m/s, 4 m/s²): the offset shows in the innovations."""
    return synthetic_log(SyntheticSpec(duration_s=8.0, omega_radps=2.0, radius_m=1.0), seed=3)


def test_loglik_is_the_gaussian_formula() -> None:
    inn = pd.DataFrame(
        {
            "dim": [3, 3, 6],
            "logdet_S": [-2.0, -1.0, 0.5],
            "nis": [1.0, 4.0, 9.0],
            "accepted": [True, False, True],
        }
    )
    expected = -0.5 * ((3 * math.log(2 * math.pi) - 2.0 + 1.0) + (6 * math.log(2 * math.pi) + 0.5 + 9.0))
    assert innovation_loglik(inn) == pytest.approx(expected, rel=1e-12)
    assert innovation_loglik(inn.assign(accepted=False)) == 0.0
    with pytest.raises(KeyError, match="logdet_S"):
        innovation_loglik(inn.drop(columns="logdet_S"))


def test_recorder_logdet_matches_a_gaussian_density(flight: Log) -> None:
    from scipy.stats import multivariate_normal

    from estwork.replay import replay

    est = replay(flight, "ekf", "reprocess", default_tuning("ekf"), init="truth")
    inn = est.innovations
    assert "logdet_S" in inn.columns and np.isfinite(inn["logdet_S"]).all()
    row = inn.iloc[5]
    k = int(row["dim"])
    # rebuild a density with the same log det and NIS: S = c·I with c from log det, ν scaled to the NIS
    c = math.exp(row["logdet_S"] / k)
    nu = np.zeros(k)
    nu[0] = math.sqrt(row["nis"] * c)
    direct = multivariate_normal(np.zeros(k), c * np.eye(k)).logpdf(nu)
    assert innovation_loglik(inn.iloc[[5]]) == pytest.approx(direct, rel=1e-9)


def test_shift_pose_stamps_moves_only_the_stamps(flight: Log) -> None:
    shifted = shift_pose_stamps(flight, -0.0125)
    assert (shifted.pose.index.to_numpy() == flight.pose.index.to_numpy() - 12_500_000).all()
    assert (shifted.pose["t_recv_ns"] == flight.pose["t_recv_ns"].to_numpy()).all()
    assert shifted.meta.pose_time_offset_s == pytest.approx(flight.meta.pose_time_offset_s - 0.0125)
    assert shift_pose_stamps(flight, 0.0) is flight


def test_motion_window_picks_the_moving_part(flight: Log) -> None:
    # freeze the first half of the pose stream: the window must lie in the second half
    pose = flight.pose.copy()
    t = pose.index.to_numpy()
    half = t[0] + (t[-1] - t[0]) // 2
    still = t < half
    pose.loc[still, ["px", "py", "pz"]] = pose.loc[still, ["px", "py", "pz"]].iloc[0].to_numpy()
    start, stop = motion_window(dataclasses.replace(flight, pose=pose), 3.0)
    assert start >= half - 300_000_000 and stop - start == 3_000_000_000


@pytest.mark.parametrize("true_error_s", [0.035, -0.06])
def test_finds_a_known_offset_within_2_ms(fast_flight: Log, true_error_s: float) -> None:
    # the sensor's clock is off by true_error_s: the offset that undoes it is -true_error_s
    log = shift_pose_stamps(fast_flight, true_error_s)
    search = OffsetSearch(
        min_s=-0.1, max_s=0.1, step_s=0.05, window_s=6.0, warmup_s=1.0, filter="ekf", init="truth"
    )
    tuning = default_tuning("ekf").with_lever_arm(SyntheticSpec().p_bs_m)
    result = estimate_pose_time_offset(log, tuning, search)
    assert abs(result.offset_s + true_error_s) < 2e-3
    assert 0 < result.std_s < 5e-3
    assert result.loglik == max(result.logliks)
    assert list(result.offsets_s) == sorted(result.offsets_s)


def test_calibrate_cli_writes_the_folder(tmp_path: Path, fast_flight: Log) -> None:
    from estwork.cli import main
    from estwork.io import save
    from estwork.outputs import is_complete

    bag = save(shift_pose_stamps(fast_flight, 0.04), tmp_path / "late.bag", format="ros1")
    out = tmp_path / "cal"
    args = [str(bag), "-o", str(out), "--filter", "ekf", "--init", "truth", "--quiet"]
    args += ["--offset-min", "-0.1", "--offset-max", "0.1", "--calib-window", "6"]
    assert main(["calibrate", *args]) == 0
    assert is_complete(out, "calibration")
    body = json.loads((out / "calibration.json").read_text())
    assert abs(body["pose_time_offset_s"] + 0.04) < 2e-3
    assert body["pose_time_offset_std_s"] > 0
    assert (out / "loglik_curve.png").stat().st_size > 1000
    assert main(["calibrate", *args]) == 1  # exists: refused without --force


def test_replay_with_auto_offset_uses_the_offset_found(tmp_path: Path, fast_flight: Log) -> None:
    import tomllib

    from estwork.cli import main
    from estwork.io import save

    bag = save(shift_pose_stamps(fast_flight, 0.03), tmp_path / "late.bag", format="ros1")
    out = tmp_path / "run"
    args = ["replay", str(bag), "--filter", "ekf", "--oosm", "reprocess", "--init", "truth", "--quiet"]
    args += [
        "--pose-time-offset",
        "auto",
        "--offset-min",
        "-0.1",
        "--offset-max",
        "0.1",
        "--calib-window",
        "6",
    ]
    assert main([*args, "-o", str(out)]) == 0
    config = tomllib.loads((out / "config.toml").read_text())
    assert abs(config["pose_time_offset_s"] + 0.03) < 2e-3
    assert config["pose_time_offset_std_s"] > 0
    hand = tmp_path / "hand"
    given = [a if a != "auto" else f"{config['pose_time_offset_s']!r}" for a in args]
    assert main([*given, "-o", str(hand)]) == 0
    auto_m = json.loads((out / "metrics.json").read_text())
    hand_m = json.loads((hand / "metrics.json").read_text())
    assert auto_m["position_rmse_m"] == pytest.approx(hand_m["position_rmse_m"], rel=1e-6)
