"""``estwork tune``: recovery of known densities, resume from evaluations, the CLI folder and bad input."""

from __future__ import annotations

import csv
import json
import math
import shlex
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from estwork.cli import main
from estwork.errors import ConfigError
from estwork.filters.tuning import MeasurementTuning, ProcessTuning, Tuning, load_tuning
from estwork.io import Log, save
from estwork.outputs import is_complete
from estwork.sim.kinematic import SyntheticSpec, synthetic_log
from estwork.tune import Objective, TuneLog, fit, parse_params
from estwork.tune.output import short_labels
from estwork.tune.window import log_window

_IMU_HZ = 100.0
_ACCEL_DENSITY = 0.04 * math.sqrt(1.0 / _IMU_HZ)  # per-sample σ 0.04 m/s² at 100 Hz, as a density
_POSITION_STD_M = 0.01


@pytest.fixture(scope="module")
def short_log() -> Log:
    spec = SyntheticSpec(
        duration_s=5.0, imu_rate_hz=_IMU_HZ, pose_rate_hz=20.0, pose_noise_std_m=_POSITION_STD_M
    )
    return synthetic_log(spec, seed=4)


def _start(log: Log, factor: float) -> Tuning:
    return Tuning(
        process=ProcessTuning(
            accel_noise_density_mps2_per_rthz=_ACCEL_DENSITY * factor, accel_bias_rw_mps3_per_rthz=1e-4
        ),
        measurement=MeasurementTuning(position_std_m=_POSITION_STD_M * factor, use_message_covariance=False),
        lever_arm_m=log.meta.p_bs or (),
    )


def test_tune_recovers_the_simulated_pose_noise_from_a_start_three_times_off(short_log: Log) -> None:
    # A 4 s log pins the measurement noise well; the accelerometer density needs a longer
    # log (figure8, 60 s: see the tune report) and is held at its simulated value here.
    names = ("position_std",)
    obj = Objective(
        [TuneLog("short", short_log, _start(short_log, 1.0))], "ekf", "naive", names, init="truth"
    )
    result = fit(obj, np.log([_POSITION_STD_M * 3.0]), profile=False, max_iterations=15)
    assert result.neg_loglik < result.neg_loglik0
    assert result.values[0] / _POSITION_STD_M == pytest.approx(1.0, rel=0.15)
    assert np.all(np.isfinite(result.std_theta)) and np.all(result.factor > 1.0)
    # the optimum is a maximum of log L: the curvature is positive definite
    assert np.all(np.linalg.eigvalsh(result.hessian) > 0)
    # and the true value lies within three sigma of the fit
    assert abs(result.theta[0] - math.log(_POSITION_STD_M)) < 3.0 * result.std_theta[0]


def test_an_interrupted_tune_resumes_from_its_evaluations_without_replaying(
    short_log: Log, tmp_path: Path
) -> None:
    evals = tmp_path / "evaluations.csv"
    names = ("position_std",)
    log = TuneLog("short", short_log, _start(short_log, 1.0))
    first = Objective([log], "ekf", "naive", names, evaluations=evals, init="truth")
    values = [first(np.array([math.log(s)])) for s in (0.01, 0.02)]
    assert first.replayed == 2
    with evals.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r["neg_loglik"]) for r in rows] == values
    again = Objective([log], "ekf", "naive", names, evaluations=evals, init="truth")
    assert again.resumed == 2
    assert [again(np.array([math.log(s)])) for s in (0.01, 0.02)] == values
    assert again.replayed == 0
    other = Objective([log], "ekf", "naive", ("accel_noise",), evaluations=evals, init="truth")
    assert other.resumed == 0  # another tune's file is not trusted


def test_tune_cli_writes_a_tuning_file_for_config_and_its_report(
    short_log: Log, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "R&D <1>").mkdir()
    bag = save(short_log, tmp_path / "R&D <1>" / "s.bag", format="ros1")
    out = tmp_path / "tuned"
    code = main(
        ["tune", str(bag), "--filter", "ekf", "--oosm", "naive", "--params", "position_std",
         "--init", "truth", "--max-iterations", "1", "--lever-arm", "0.03,-0.07,0.1",
         "-o", str(out), "--quiet"]
    )  # fmt: skip
    assert code == 0, capsys.readouterr().err
    assert is_complete(out, "tune")
    for name in ("tuning.toml", "evaluations.csv", "fit.json", "index.html", "figures/loglik_profile.png"):
        assert (out / name).is_file(), name
    assert not (tmp_path / "tuned.partial").exists()
    recorded = json.loads((out / "fit.json").read_text())["command"]  # this command, not the process's argv
    assert recorded.startswith(f"estwork tune {shlex.quote(str(bag))} --filter ekf --oosm naive")
    assert recorded.endswith("--quiet")
    tuning = load_tuning(out / "tuning.toml")
    assert tuning.measurement.use_message_covariance is False
    assert 0.001 < tuning.measurement.position_std_m < 0.1  # one iteration from the seed tuning
    assert tuning.lever_arm_m == (0.03, -0.07, 0.1)  # given on the command line, so kept
    page = (out / "index.html").read_text(encoding="utf-8")
    assert '<span title="' + str(bag).replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;") in page
    assert ">s.bag</span></td><td>loglik</td>" in page  # the log by its name; its whole path on hover
    assert "R&D <1>" not in page  # no markup from a path


def test_logs_are_shown_by_as_few_trailing_parts_as_tell_them_apart() -> None:
    assert short_labels(["/w/datasets/figure8.bag"]) == {"/w/datasets/figure8.bag": "figure8.bag"}
    euroc = ["/d/a/MH_01/mav0", "/d/b/MH_02/mav0"]
    assert short_labels(euroc) == {euroc[0]: "MH_01/mav0", euroc[1]: "MH_02/mav0"}
    twins = ["/d/a/x.bag", "/e/a/x.bag"]
    assert short_labels(twins) == {twins[0]: "d/a/x.bag", twins[1]: "e/a/x.bag"}
    assert short_labels(["x.bag"]) == {"x.bag": "x.bag"}


def test_unknown_params_are_one_clear_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(ConfigError, match="unknown parameter 'accel_nois'"):
        parse_params("accel_nois,position_std")
    code = main(
        ["tune", str(tmp_path / "x.bag"), "--filter", "ekf", "--params", "bogus", "-o", str(tmp_path / "o")]
    )
    err = capsys.readouterr().err.strip()
    assert code == 1
    assert err.startswith("estwork: error: --params: unknown parameter 'bogus'")
    assert "\n" not in err


def test_the_tune_window_keeps_the_seconds_with_the_most_motion_and_their_truth(flight: Log) -> None:
    part = log_window(flight, 4.0)
    t_imu = part.imu.index.to_numpy()
    assert 3.9 < (t_imu[-1] - t_imu[0]) * 1e-9 <= 4.0
    assert len(part.imu) < len(flight.imu)
    t_pose = part.pose.index.to_numpy()
    assert t_imu[0] <= t_pose[0] and t_pose[-1] <= t_imu[-1]
    assert part.truth is not None
    assert part.truth.index[0] <= t_imu[0] and part.truth.index[-1] >= t_imu[-1]
    assert log_window(flight, 60.0).imu.equals(flight.imu)  # shorter than the window: whole


def test_tune_cli_fits_on_a_window_and_records_it(
    short_log: Log, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "R&D <1>").mkdir()
    bag = save(short_log, tmp_path / "R&D <1>" / "s.bag", format="ros1")
    out = tmp_path / "tuned"
    code = main(
        ["tune", str(bag), "--filter", "ekf", "--oosm", "naive", "--params", "position_std",
         "--init", "truth", "--max-iterations", "1", "--lever-arm", "0.03,-0.07,0.1",
         "--window-s", "3", "-o", str(out), "--quiet"]
    )  # fmt: skip
    assert code == 0, capsys.readouterr().err
    summary = json.loads((out / "fit.json").read_text())
    assert summary["window_s"] == 3.0
    (run,) = summary["logs"].values()
    assert run["start"]["loglik"] != 0.0


def _late_and_early(log: Log, jitter_s: float, seed: int) -> Log:
    """The log with each pose taken ``δt ~ N(0, jitter_s²)`` off its stamp (the truth's velocity × δt)."""
    rng = np.random.default_rng(seed)
    pose = log.pose.copy()
    assert log.truth is not None
    t_truth, t_pose = log.truth.index.to_numpy(), pose.index.to_numpy()
    dt_s = rng.normal(0.0, jitter_s, len(pose))
    for axis in "xyz":
        v = np.interp(t_pose, t_truth, log.truth[f"v{axis}"].to_numpy())
        pose[f"p{axis}"] = pose[f"p{axis}"].to_numpy() + v * dt_s
    return replace(log, pose=pose)


def test_tune_recovers_a_simulated_pose_stamp_jitter() -> None:
    jitter_s = 0.02
    spec = SyntheticSpec(
        duration_s=20.0,
        imu_rate_hz=_IMU_HZ,
        radius_m=2.0,
        omega_radps=1.0,
        pose_noise_std_m=0.002,
        pose_delay_s=0.0,  # naive is then exact
    )
    log = _late_and_early(synthetic_log(spec, seed=5), jitter_s, seed=6)
    start = replace(
        _start(log, 1.0),
        measurement=MeasurementTuning(
            position_std_m=0.002, use_message_covariance=False, stamp_jitter_s=0.005
        ),
    )
    assert parse_params("stamp_jitter") == ("stamp_jitter",)
    obj = Objective([TuneLog("jittered", log, start)], "ekf", "naive", ("stamp_jitter",), init="truth")
    result = fit(obj, np.log([0.005]), profile=False, max_iterations=15)
    assert result.neg_loglik < result.neg_loglik0
    # within 20 %: the model's velocity (a 0.2 s chord of the noisy track) and its diagonal
    # R only approximate the rank-one σ_t² v vᵀ of the simulated errors
    assert result.values[0] / jitter_s == pytest.approx(1.0, rel=0.2)
    # fitting the jitter keeps the sensor's own noise model (no message covariance switch)
    fitted = obj.tuning_for(obj.logs[0], result.theta)
    assert fitted.measurement.position_std_m == 0.002
    assert fitted.measurement.stamp_jitter_s == pytest.approx(result.values[0])


def test_a_factor_the_fit_could_not_estimate_is_said_so_not_printed_as_nan() -> None:
    from estwork.tune.output import factor_text

    assert factor_text(1.2345) == "x/÷ 1.23"
    assert "nan" not in factor_text(math.nan) and "n/a" in factor_text(math.nan)


def test_a_log_given_twice_is_one_clear_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """It would count twice in the likelihood and halve the reported uncertainty."""
    from estwork.io import save
    from estwork.sim.kinematic import SyntheticSpec, synthetic_log

    bag = save(synthetic_log(SyntheticSpec(duration_s=1.0), seed=2), tmp_path / "x.bag", format="ros1")
    other = tmp_path / "sub" / ".." / "x.bag"
    (tmp_path / "sub").mkdir()
    argv = [
        "tune",
        str(bag),
        str(other),
        "--filter",
        "ekf",
        "--params",
        "position_std",
        "-o",
        str(tmp_path / "o"),
    ]
    assert main(argv) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("estwork: error: log") and "given twice" in err and "\n" not in err
    assert not (tmp_path / "o").exists()
