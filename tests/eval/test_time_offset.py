"""The clock-offset search finds a known offset on a simulated flight, and the likelihood is the formula."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from estwork.errors import DataError
from estwork.eval.likelihood import innovation_loglik
from estwork.eval.time_offset import (
    OffsetSearch,
    estimate_pose_time_offset,
    lr_interval,
    motion_window,
    shift_pose_stamps,
)
from estwork.filters import default_tuning
from estwork.filters.tuning import InitialTuning, Tuning
from estwork.io import Log
from estwork.sim.kinematic import SyntheticSpec, synthetic_log


@pytest.fixture(scope="module")
def fast_flight() -> Log:
    """8 s of a fast circle (2 m/s, 4 m/s²): the offset shows in the innovations."""
    return synthetic_log(SyntheticSpec(duration_s=8.0, omega_radps=2.0, radius_m=1.0), seed=3)


KNOWN_START_TOML = "[initial]\np0_var = [0, 0, 0, 0, 0, 0, 0, 0, 0]\n"
"""``--init truth`` starts at the truth: a zero initial covariance says so (a short window
with an uncertain accelerometer bias lets the bias take up part of the offset's effect)."""


def known_start_tuning() -> Tuning:
    """The ``ekf`` defaults with the synthetic flight's lever arm and :data:`KNOWN_START_TOML`'s P0."""
    tuning = default_tuning("ekf").with_lever_arm(SyntheticSpec().p_bs_m)
    return dataclasses.replace(tuning, initial=InitialTuning(p0_var=(0.0,) * 9))


def known_start_config(folder: Path) -> list[str]:
    """``--config FILE`` holding :data:`KNOWN_START_TOML`, written in ``folder``."""
    path = folder / "known_start.toml"
    path.write_text(KNOWN_START_TOML, encoding="utf-8")
    return ["--config", str(path)]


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
    result = estimate_pose_time_offset(log, known_start_tuning(), search)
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
    args = [
        str(bag),
        "-o",
        str(out),
        "--filter",
        "ekf",
        "--init",
        "truth",
        "--quiet",
        *known_start_config(tmp_path),
    ]
    args += ["--offset-min", "-0.1", "--offset-max", "0.1", "--calib-window", "6"]
    assert main(["calibrate", *args]) == 0
    assert is_complete(out, "calibration")
    body = json.loads((out / "calibration.json").read_text())
    assert abs(body["pose_time_offset_s"] + 0.04) < 2e-3
    assert body["pose_time_offset_std_s"] > 0
    assert (out / "loglik_curve.png").stat().st_size > 1000
    assert main(["calibrate", *args]) == 1  # exists: refused without --force
    # searched around a given offset: every offset written is the total, the value to pass
    again = tmp_path / "cal2"
    argv = [a if a != str(out) else str(again) for a in args]
    assert main(["calibrate", *argv, "--pose-time-offset", "-0.03"]) == 0
    total = json.loads((again / "calibration.json").read_text())
    low, high = total["pose_time_offset_interval95_s"]
    assert abs(total["pose_time_offset_s"] + 0.04) < 2e-3
    assert low < total["pose_time_offset_s"] < high and abs(0.5 * (low + high) + 0.04) < 3e-3
    assert max(total["curve"]["offset_s"]) == pytest.approx(0.1 - 0.03)


def test_replay_with_auto_offset_uses_the_offset_found(tmp_path: Path, fast_flight: Log) -> None:
    import tomllib

    from estwork.cli import main
    from estwork.io import save

    bag = save(shift_pose_stamps(fast_flight, 0.03), tmp_path / "late.bag", format="ros1")
    out = tmp_path / "run"
    args = ["replay", str(bag), "--filter", "ekf", "--oosm", "reprocess", "--init", "truth", "--quiet"]
    args += known_start_config(tmp_path)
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


def test_lr_interval_of_a_gaussian_curve_is_its_95_percent_interval() -> None:
    from scipy.stats import norm

    tau0, sigma = 0.021, 0.004
    offsets = np.linspace(-0.1, 0.1, 2001)
    logliks = 7.0 - 0.5 * ((offsets - tau0) / sigma) ** 2  # log L of a normal likelihood
    best = float(offsets[np.argmax(logliks)])
    low, high = lr_interval(offsets, logliks, best)
    half = float(norm.ppf(0.975)) * sigma  # Wilks: the LR interval of a normal is ±1.96σ
    assert low == pytest.approx(best - half, abs=2e-4)
    assert high == pytest.approx(best + half, abs=2e-4)
    # five evaluations only, 50 ms apart around a 4 ms curve: refined by bisection on the curve itself
    sparse = np.array([-0.1, -0.05, 0.0, 0.021, 0.05, 0.1])

    def curve(tau: float) -> float:
        return 7.0 - 0.5 * ((tau - tau0) / sigma) ** 2

    lows, highs = lr_interval(sparse, np.array([curve(t) for t in sparse]), tau0, score=curve, tol_s=1e-5)
    assert lows == pytest.approx(tau0 - half, abs=2e-5) and highs == pytest.approx(tau0 + half, abs=2e-5)
    coarse = lr_interval(sparse, np.array([curve(t) for t in sparse]), tau0)  # straight lines cut it short
    assert coarse[1] is not None and coarse[1] - tau0 < 0.8 * half
    # the curve stays within 1.92 nats of its top on the right: that end is open
    low2, high2 = lr_interval(
        offsets[offsets <= tau0 + 0.5 * half], logliks[offsets <= tau0 + 0.5 * half], best
    )
    assert low2 == pytest.approx(low) and high2 is None


@pytest.fixture(scope="module")
def still_flight() -> Log:
    """8 s hovering in x, y (a slow 0.2 m vertical swell): the clock offset barely shows."""
    return synthetic_log(SyntheticSpec(duration_s=8.0, radius_m=0.0, omega_radps=0.5), seed=4)


STILL_ARGS = ["--filter", "ekf", "--init", "truth", "--offset-min", "-0.1", "--offset-max", "0.1"]
STILL_ARGS += ["--calib-window", "6"]


def test_a_log_that_does_not_fix_its_offset_is_flagged_and_auto_refuses(
    tmp_path: Path, still_flight: Log, fast_flight: Log, capsys: pytest.CaptureFixture[str]
) -> None:
    from estwork.cli import main
    from estwork.io import save

    search = OffsetSearch(min_s=-0.1, max_s=0.1, window_s=6.0, warmup_s=1.0, filter="ekf", init="truth")
    tuning = known_start_tuning()
    moving = estimate_pose_time_offset(fast_flight, tuning, search)
    assert moving.identified
    low, high = moving.interval_s
    assert low is not None and high is not None
    assert low < moving.offset_s < high and high - low < 4 * 1.96 * moving.std_s
    still = estimate_pose_time_offset(still_flight, tuning, search)
    assert not still.identified
    assert None in still.interval_s

    bag = save(still_flight, tmp_path / "still.bag", format="ros1")
    capsys.readouterr()
    assert main(["calibrate", str(bag), "-o", str(tmp_path / "cal"), *STILL_ARGS]) == 0
    err = capsys.readouterr().err
    assert "does not determine the clock offset of /pose" in err and "+0.1 s" in err
    assert "calibrate: offset" not in err  # per-candidate progress only on a terminal
    body = json.loads((tmp_path / "cal" / "calibration.json").read_text())
    assert body["identified"] is False and None in body["pose_time_offset_interval95_s"]

    run = tmp_path / "run"
    argv = ["replay", str(bag), "--oosm", "reprocess", "--quiet", "--pose-time-offset", "auto", *STILL_ARGS]
    assert main([*argv, "-o", str(run)]) == 1
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("estwork:")]
    assert len(lines) == 1 and "--pose-time-offset auto" in lines[0] and "--pose-time-offset S" in lines[0]
    assert not run.exists()


def test_a_log_without_poses_is_one_clear_error(fast_flight: Log) -> None:
    empty = dataclasses.replace(fast_flight, pose=fast_flight.pose.iloc[:0])
    with pytest.raises(DataError, match="holds no pose samples"):
        estimate_pose_time_offset(empty, default_tuning("ekf"), OffsetSearch(filter="ekf", init="truth"))


@pytest.mark.parametrize("name", ["ekf", "eskf"])
def test_a_simulated_log_without_offset_calibrates_to_zero(tmp_path: Path, name: str) -> None:
    """Would fail if a filter paired a sample with another period's attitude (the eskf once read +12 ms)."""
    from estwork.cli import main

    bag = Path(__file__).parents[2] / "datasets" / "figure8.bag"
    out = tmp_path / "cal"
    args = ["calibrate", str(bag), "--filter", name, "--init", "truth", "--quiet", "-o", str(out)]
    assert main([*args, "--offset-min", "-0.06", "--offset-max", "0.06", "--offset-step", "0.03"]) == 0
    body = json.loads((out / "calibration.json").read_text())
    assert body["identified"]
    assert abs(body["pose_time_offset_s"]) < 5e-3  # the simulator stamps its poses at the truth's time


@pytest.mark.parametrize(
    "argv",
    [
        ["calibrate", "BAG", "-o", "OUT"],
        ["replay", "BAG", "--filter", "ekf", "--pose-time-offset", "auto", "-o", "OUT"],
        ["tune", "BAG", "--filter", "ekf", "-o", "OUT"],
    ],
    ids=["calibrate", "replay-auto", "tune"],
)
def test_a_log_without_poses_is_one_line_for_every_command_that_needs_them(
    tmp_path: Path, fast_flight: Log, capsys: pytest.CaptureFixture[str], argv: list[str]
) -> None:
    from estwork.cli import main
    from estwork.io import save

    bag = save(
        dataclasses.replace(fast_flight, pose=fast_flight.pose.iloc[:0]), tmp_path / "imu.bag", format="ros1"
    )
    out = tmp_path / "out"
    capsys.readouterr()
    assert main([str(bag) if a == "BAG" else str(out) if a == "OUT" else a for a in argv] + ["--quiet"]) == 1
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("estwork: error:") and "no pose" in lines[0], lines
    assert "--pose-topic" in lines[0] and not out.exists()


def test_a_step_wider_than_the_range_tries_only_its_ends(
    fast_flight: Log,
) -> None:
    search = OffsetSearch(
        min_s=-0.1, max_s=0.1, step_s=5.0, window_s=6.0, warmup_s=1.0, filter="ekf", init="truth"
    )
    result = estimate_pose_time_offset(fast_flight, known_start_tuning(), search)
    assert (
        min(result.offsets_s) >= -0.1 - 0.01 and max(result.offsets_s) <= 0.1 + 0.01
    )  # ± the curvature step


def test_pose_stamps_that_miss_the_imu_are_one_clear_error(fast_flight: Log) -> None:
    with pytest.raises(DataError, match="do not overlap the IMU's"):
        estimate_pose_time_offset(
            shift_pose_stamps(fast_flight, 1000.0), known_start_tuning(), OffsetSearch()
        )


def test_an_offset_that_throws_the_filter_off_scores_minus_inf_and_the_search_goes_on(
    fast_flight: Log, monkeypatch: pytest.MonkeyPatch
) -> None:
    from estwork.eval import time_offset
    from estwork.replay import DivergenceError
    from estwork.replay.engine import replay as real

    calls: list[int] = []

    def diverge_far_right(log: Log, *args: object, **kwargs: object) -> object:
        calls.append(1)
        if len(calls) == 5:  # the grid's last candidate, +0.1 s (grid -0.1 … +0.1 by 0.05)
            msg = "diverged"
            raise DivergenceError(msg, None)  # type: ignore[arg-type]
        return real(log, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(time_offset, "replay", diverge_far_right)
    log = shift_pose_stamps(fast_flight, 0.035)
    search = OffsetSearch(min_s=-0.1, max_s=0.1, window_s=6.0, warmup_s=1.0, filter="ekf", init="truth")
    result = estimate_pose_time_offset(log, known_start_tuning(), search)
    assert result.logliks[-1] == -math.inf and abs(result.offset_s + 0.035) < 2e-3 and result.identified


C3_TUNING = Path(__file__).parents[2] / "estwork" / "filters" / "tunings" / "euroc_c3_sim.toml"


def _figure8_ekf(orientation: str) -> tuple[Log, Tuning, OffsetSearch]:
    """figure8.bag with the search and tuning ``calibrate --filter ekf --init truth --config C3`` uses."""
    from estwork.cli import build_parser
    from estwork.cli.calibrate import resolve_tuning, search_from_args
    from estwork.cli.info import load_selected

    bag = Path(__file__).parents[2] / "datasets" / "figure8.bag"
    argv = ["calibrate", str(bag), "--filter", "ekf", "--init", "truth", "--config", str(C3_TUNING)]
    argv += ["-o", "x"]
    args = build_parser().parse_args(argv)
    log = load_selected(args)
    tuning = dataclasses.replace(resolve_tuning(args, log), imu_orientation=orientation)
    return log, tuning, search_from_args(args)


def test_the_ekf_finds_known_offsets_within_2_ms_with_the_simulators_orientation_model() -> None:
    """The simulator's IMU orientation is force aligned: taken as an attitude, the ekf's body-frame
    bias leaves an acceleration error that grows with the velocity and reads as +3 to +4 ms."""
    log, tuning, search = _figure8_ekf("force_aligned")
    for tau_s in (0.037, -0.023):
        found = estimate_pose_time_offset(shift_pose_stamps(log, -tau_s), tuning, search).offset_s
        assert abs(found - tau_s) < 2e-3, (tau_s, found)
    log, tuning, search = _figure8_ekf("attitude")
    found = estimate_pose_time_offset(shift_pose_stamps(log, -0.037), tuning, search).offset_s
    assert found - 0.037 > 3e-3  # the seed's bias model on this log: biased, as the docstring says


def test_the_ekf_likelihood_has_no_step_at_an_imu_stamp() -> None:
    """Shifting the poses 1 µs across an IMU stamp barely moves log L (a cut step measured with
    the later sample's attitude once made it jump by about a nat)."""
    from estwork.replay import replay

    log, tuning, _ = _figure8_ekf("force_aligned")
    t_end = int(log.imu.index[0]) + 15_000_000_000
    log = dataclasses.replace(
        log,
        imu=log.imu[log.imu.index < t_end],
        pose=log.pose[log.pose.index < t_end],
        truth=None if log.truth is None else log.truth[log.truth.index < t_end],
    )
    stamps = set(log.imu.index.to_numpy().tolist())
    assert all(int(t) in stamps for t in log.pose.index[:20])  # the poses sit on IMU stamps

    def loglik(shift_s: float) -> float:
        shifted = shift_pose_stamps(log, shift_s)
        est = replay(shifted, "ekf", "reprocess", tuning, init="truth", backend="filterpy")
        inn = est.innovations
        inside = (inn.index > log.imu.index[0] + 1_000_000_000) & (inn.index < t_end - 1_000_000_000)
        return innovation_loglik(inn[inside])  # the same poses (none lost at either end)

    assert abs(loglik(1e-6) - loglik(-1e-6)) < 0.05


def test_log_l_has_no_step_where_a_shifted_pose_stamp_crosses_the_start_of_the_slice() -> None:
    """Every candidate replays the same poses: one that slipped before the slice's first IMU sample
    at some offsets used to be left out there, and log L stepped by about a nat (a false optimum)."""
    from estwork.eval.time_offset import _Scorer
    from estwork.filters.registry import default_tuning
    from estwork.sim.kinematic import SyntheticSpec, synthetic_log

    log = synthetic_log(SyntheticSpec(duration_s=12.0), seed=3)
    score = _Scorer(log, default_tuning("eskf"), OffsetSearch(filter="eskf", init="truth", window_s=6.0))
    first = int(score.log.imu.index[0])
    t_next = int(log.pose.index[log.pose.index > first][0])
    tau = (first - t_next) / 1e9  # here that pose's shifted stamp meets the first IMU sample
    assert -0.3 <= tau < 0
    a, b, c = score(tau - 3e-4), score(tau - 1e-4), score(tau + 1e-4)
    assert abs((c - b) - (b - a)) < 0.05  # was 0.94 nats


def test_the_curvature_is_the_parabolas_over_the_interval_not_the_roughness_between_samples() -> None:
    """A curve rough on a scale of milliseconds: three points 2 ms apart see the roughness."""
    from estwork.eval.time_offset import FIT_POINTS, _fitted_curvature

    tau, sigma = -0.037, 0.0018

    def loglik(t: float) -> float:
        ripple = 0.15 * (np.cos(2 * np.pi * (t - tau) / 0.003) - 1)  # a 3 ms roughness, 0.3 nats deep
        return float(-0.5 * ((t - tau) / sigma) ** 2 - ripple)

    low, high = tau - 1.96 * sigma, tau + 1.96 * sigma  # the 95 % interval of the parabola alone
    h = 0.002
    cache = {
        round(t * 1e9): loglik(float(t)) for t in [*np.linspace(low, high, FIT_POINTS), tau - h, tau, tau + h]
    }
    local = (loglik(tau + h) - 2 * loglik(tau) + loglik(tau - h)) / h**2
    fitted = _fitted_curvature(cache, tau, low, high, local)
    assert 1 / np.sqrt(-fitted) == pytest.approx(sigma, rel=0.05)
    assert 1 / np.sqrt(-local) == pytest.approx(2.26e-3, rel=0.01)  # 25 % wide of it
    few = dict(list(cache.items())[:4])
    assert _fitted_curvature(few, tau, low, high, local) == local  # too few points: the local one
    upward = {k: -v for k, v in cache.items()}
    assert _fitted_curvature(upward, tau, low, high, local) == local


def test_an_offset_beyond_the_range_is_told_apart_from_a_log_that_moves_too_little(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The curve rises to an end of the range: the warning says the offset may lie beyond it."""
    from estwork.cli import main
    from estwork.io import load, save

    root = Path(__file__).parents[2]
    late = shift_pose_stamps(load(root / "datasets" / "figure8.bag"), 0.1)
    bag = save(late, tmp_path / "late", format="parquet")
    capsys.readouterr()
    config = str(root / "estwork" / "filters" / "tunings" / "euroc_c3_sim.toml")
    args = ["calibrate", str(bag), "--filter", "ekf", "--init", "truth", "--config", config, "--quiet"]
    args += [
        "--offset-min",
        "-0.06",
        "--offset-max",
        "0.06",
        "--offset-step",
        "0.03",
        "-o",
        str(tmp_path / "c"),
    ]
    assert main(args) == 0
    err = capsys.readouterr().err
    assert "highest at the end of the range (-0.06 s)" in err and "moves too little" not in err, err
    assert "--init truth" not in err.split("highest", 1)[1]  # the replay already starts from the truth
    body = json.loads((tmp_path / "c" / "calibration.json").read_text())
    assert body["identified"] is False and body["pose_time_offset_std_s"] is None
    assert body["pose_time_offset_s"] == pytest.approx(-0.06)
    assert (
        min(body["curve"]["offset_s"]) >= -0.06 and max(body["curve"]["offset_s"]) <= 0.06
    )  # no point outside
    low, high = body["pose_time_offset_interval95_s"]
    assert low is None and high is not None and high >= body["pose_time_offset_s"]  # it holds the estimate


def test_an_offset_from_too_few_measurements_is_not_identified_and_auto_refuses(
    tmp_path: Path, fast_flight: Log, capsys: pytest.CaptureFixture[str]
) -> None:
    from estwork.cli import main
    from estwork.eval.time_offset import MIN_SCORED
    from estwork.io import save

    sparse = dataclasses.replace(fast_flight, pose=fast_flight.pose.iloc[::12])  # a pose every 0.6 s
    bag = save(sparse, tmp_path / "sparse.bag", format="ros1")
    args = ["--filter", "ekf", "--init", "truth", *known_start_config(tmp_path), "--calib-window", "6"]
    capsys.readouterr()
    assert main(["calibrate", str(bag), "-o", str(tmp_path / "cal"), *args]) == 0
    err = capsys.readouterr().err
    body = json.loads((tmp_path / "cal" / "calibration.json").read_text())
    assert body["measurements_scored"] < MIN_SCORED
    assert body["identified"] is False and body["pose_time_offset_std_s"] is None
    assert f"were scored (at least {MIN_SCORED} fix a clock offset)" in err
    run = tmp_path / "run"
    argv = ["replay", str(bag), "--oosm", "reprocess", "--quiet", "--pose-time-offset", "auto", *args]
    assert main([*argv, "-o", str(run)]) == 1
    assert "--pose-time-offset auto" in capsys.readouterr().err and not run.exists()
