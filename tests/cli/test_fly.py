"""``estwork fly``: the flight folder, its scores recomputed, the replay of its log, divergence, errors."""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from estwork.cli import main
from estwork.cli.fly import (
    MAX_POSITION_ERROR_M,
    default_flight_tuning,
    default_gains,
    divergence_check,
    flight_tuning,
)
from estwork.control.gain_files import load_gains
from estwork.control.scores import SEED_SCORES
from estwork.report.flight_page import ESTIMATION_FIGURES, FLIGHT_FIGURES
from estwork.sim import load_scenario
from estwork.sim.closed_loop import fly

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


@pytest.fixture(scope="module")
def flights(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A 15 s hover on truth and on ekf/reprocess."""
    base = tmp_path_factory.mktemp("fly")
    runs = {"truth": base / "truth", "ekf": base / "ekf"}
    common = ["fly", "t3_1_hover", "--duration", "15", "--quiet"]
    assert main([*common, "--on-truth", "-o", str(runs["truth"])]) == 0
    assert main([*common, "--filter", "ekf", "--oosm", "reprocess", "-o", str(runs["ekf"])]) == 0
    return runs


def _recomputed(flight: pd.DataFrame, window_start_s: float = 10.0) -> tuple[float, float]:
    """Position and angular-velocity RMS over ``t ≥ window_start_s``, straight from the columns."""
    t_s = (flight.index.to_numpy() - flight.index[0]) * 1e-9
    w = t_s >= window_start_s
    dx = flight[["px", "py", "pz"]].to_numpy() - flight[["ref_px", "ref_py", "ref_pz"]].to_numpy()
    pos = np.sqrt(np.mean(np.sum(dx[w] ** 2, axis=1)))
    rate = np.sqrt(np.mean(np.sum(flight[["wx", "wy", "wz"]].to_numpy()[w] ** 2, axis=1)))
    return float(pos), float(rate)


@pytest.mark.parametrize("mode", ["truth", "ekf"])
def test_the_flight_folder_holds_the_flight_and_scores_that_recompute(
    flights: dict[str, Path], mode: str
) -> None:
    run = flights[mode]
    flight = pd.read_parquet(run / "flight.parquet")
    cols = {"px", "py", "pz", "qx", "qy", "qz", "qw", "wx", "wy", "wz", "ref_px", "ref_py", "ref_pz"}
    cols |= {f"w{i}" for i in range(1, 7)} | {"fx", "fy", "fz"}
    assert cols <= set(flight.columns)
    assert (flight.index[-1] - flight.index[0]) * 1e-9 == pytest.approx(15.0)
    m = json.loads((run / "metrics.json").read_text())
    pos, rate = _recomputed(flight)
    assert m["position_rms_m"] == pytest.approx(pos, rel=1e-12)
    assert m["angular_velocity_rms_radps"] == pytest.approx(rate, rel=1e-12)
    assert m["settling_time_s"] is None  # still air: no disturbance to settle from
    assert m["seed_scores"] == SEED_SCORES["t3_1_hover"].as_dict()
    assert pos < 0.1 and rate < 0.1  # a stable hover
    cfg = tomllib.loads((run / "config.toml").read_text())
    assert cfg["scenario"] == "t3_1_hover" and cfg["command"].startswith("estwork fly t3_1_hover")
    if mode == "truth":
        assert cfg["gains_file"] == "t3_1_hover" and not (run / "estimates.parquet").exists()
    else:
        assert cfg["gains_file"] == "t3_1_hover_ekf_reprocess"
        assert m["estimation"]["position_rmse_m"] < 0.05
        assert m["estimation"]["updates_applied"] > 140


@pytest.mark.parametrize("mode", ["truth", "ekf"])
def test_the_flight_folder_has_a_report_with_the_scores_and_the_figures(
    flights: dict[str, Path], mode: str
) -> None:
    run = flights[mode]
    page = (run / "report.html").read_text(encoding="utf-8")
    assert "<table id=scores>" in page and "position RMS (position_rms_m)" in page
    m = json.loads((run / "metrics.json").read_text())
    assert f"{m['position_rms_m']:.4f} m" in page and "0.0270 m" in page  # this flight and the seed's
    names = {p.name for p in (run / "figures").glob("*.png")}
    expected = {f"flight_{n}.png" for n in FLIGHT_FIGURES}
    if mode == "ekf":
        expected |= {f"flight_{n}.png" for n in ESTIMATION_FIGURES}
    assert names == expected
    assert page.count('src="data:image/png;base64,') == len(expected)


def test_the_online_estimates_equal_a_replay_of_the_recorded_log(
    flights: dict[str, Path], tmp_path: Path
) -> None:
    run = flights["ekf"]
    out = tmp_path / "replay"
    code = main(
        [
            "replay",
            str(run / "log"),
            "--filter",
            "ekf",
            "--oosm",
            "reprocess",
            "--config",
            str(run / "tuning.toml"),
            "--quiet",
            "-o",
            str(out),
        ]
    )
    assert code == 0
    for name in ("estimates.parquet", "estimates_filtered.parquet"):
        a, b = pd.read_parquet(run / name), pd.read_parquet(out / name)
        assert list(a.index) == list(b.index)
        cols = [c for c in a.columns if c != "nees_pv"]
        np.testing.assert_allclose(a[cols].to_numpy(), b[cols].to_numpy(), rtol=0, atol=1e-9)
    inn_a, inn_b = pd.read_parquet(run / "innovations.parquet"), pd.read_parquet(out / "innovations.parquet")
    # the replay also applies the pose arriving after the last IMU sample (the flight has ended then)
    common = inn_a.index
    np.testing.assert_allclose(
        inn_a[["nu_0", "nu_1", "nu_2"]].to_numpy(),
        inn_b.loc[common, ["nu_0", "nu_1", "nu_2"]].to_numpy(),
        atol=1e-9,
    )


def test_default_gains_prefer_the_estimators_file() -> None:
    assert default_gains("t3_1_hover", "ekf_reprocess") == "t3_1_hover_ekf_reprocess"
    assert default_gains("t3_1_hover", "eskf_naive") == "t3_1_hover"
    assert default_gains("t3_1_hover", None) == "t3_1_hover"
    assert default_gains("figure8", None) is None


def test_a_task_with_a_shipped_flight_tuning_flies_on_it_and_the_others_on_the_c3_tuning() -> None:
    from estwork.filters.tuning import load_tuning
    from estwork.sim import load_scenario

    own = default_flight_tuning("t3_2_wind", "ekf")
    assert Path(own).name == "flight_t3_2_wind_ekf.toml"
    assert Path(default_flight_tuning("t3_2_wind", "eskf")).name == "euroc_c3_sim.toml"
    assert Path(default_flight_tuning("t3_3_gust", "ekf")).name == "euroc_c3_sim.toml"
    # the flight's tuning is the shipped file's noise, with the scenario's pose mount filled in
    sc = load_scenario("t3_2_wind")
    tuning = flight_tuning(sc, "ekf", None)
    shipped = load_tuning(own)
    assert tuning.process == shipped.process and tuning.measurement == shipped.measurement
    assert tuning.lever_arm_m == pytest.approx(sc.pose.p_bs_m)


def test_the_divergence_check_names_the_cause() -> None:
    check = divergence_check(838.0, 0.01)
    s = np.zeros(19)
    s[9], s[13:] = 1.0, 400.0
    ref = np.zeros(3)
    assert check(1.0, s, ref) is None
    far = s.copy()
    far[0] = MAX_POSITION_ERROR_M + 1
    assert "from the reference" in (check(1.0, far, ref) or "")
    nan = s.copy()
    nan[3] = np.nan
    assert "not finite" in (check(1.0, nan, ref) or "")
    sat = s.copy()
    sat[13:] = 838.0
    causes = [check(1.0, sat, ref) for _ in range(100)]
    assert causes[:99] == [None] * 99 and "saturated" in (causes[99] or "")


def test_a_stopped_flight_keeps_what_was_flown() -> None:
    sc = replace(load_scenario("t3_1_hover"), duration_s=3.0)
    r = fly(sc, load_gains("t3_1_hover"), stop=lambda t, s, p: "test stop" if t >= 1.5 else None)
    assert r.stopped == "at 1.50 s: test stop"
    assert (r.sim.flight.index[-1] - r.sim.flight.index[0]) * 1e-9 == pytest.approx(1.5)
    assert r.scores is None  # ended before the 10 s window
    assert len(r.attitude) == len(r.sim.flight) - 1


def test_a_stopped_flights_log_holds_the_samples_it_flew_on() -> None:
    sc = replace(load_scenario("t3_1_hover"), duration_s=3.0)
    whole = fly(sc, load_gains("t3_1_hover"), window_start_s=1.0)
    cut = fly(sc, load_gains("t3_1_hover"), stop=lambda t, s, p: "test stop" if t >= 1.5 else None)
    for name in ("imu", "pose", "truth"):
        a, b = getattr(cut.sim.log, name), getattr(whole.sim.log, name)
        assert 0 < len(a) < len(b), name
        pd.testing.assert_frame_equal(a, b.iloc[: len(a)], check_exact=True, obj=name)


def _scenario(tmp_path: Path, delay_s: float, duration_s: float) -> Path:
    path = tmp_path / "scenario.toml"
    path.write_text(f'name = "delayed"\nduration_s = {duration_s}\n[pose]\ndelay_s = {delay_s}\n')
    return path


def test_a_pose_delay_between_imu_ticks_is_kept_and_the_log_replays_to_the_flight(tmp_path: Path) -> None:
    run, again = tmp_path / "run", tmp_path / "replay"
    common = ["--filter", "ekf", "--oosm", "naive", "--quiet", "-o"]
    assert main(["fly", str(_scenario(tmp_path, 0.015, 11.0)), *common, str(run)]) == 0
    pose = pd.read_parquet(run / "log" / "pose.parquet")
    np.testing.assert_array_equal(pose["t_recv_ns"].to_numpy() - pose.index.to_numpy(), 15_000_000)
    assert main(["replay", str(run / "log"), "--config", str(run / "tuning.toml"), *common, str(again)]) == 0
    a, b = pd.read_parquet(run / "estimates.parquet"), pd.read_parquet(again / "estimates.parquet")
    assert list(a.index) == list(b.index)
    cols = [c for c in a.columns if c != "nees_pv"]
    np.testing.assert_allclose(a[cols].to_numpy(), b[cols].to_numpy(), rtol=0, atol=1e-9)
    lag_s = json.loads((run / "metrics.json").read_text())["estimation"]["measurement_lag_median_s"]
    assert lag_s == pytest.approx(0.015)


def test_a_flight_whose_estimator_gets_no_pose_says_so(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(
        ["fly", str(_scenario(tmp_path, 50.0, 11.0)), "--filter", "ekf", "-q", "-o", str(tmp_path / "r")]
    )
    err = capsys.readouterr().err
    assert code == 0
    assert "no measurement was ever applied (110 in the log" in err and "110 arriving after the end" in err, (
        err
    )


def test_a_diverging_flight_stops_with_a_message_and_keeps_its_data(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    gains = tmp_path / "wild.toml"
    gains.write_text(
        "[controller]\nc_x = 40\nc_xdot = 40\nlambda_x = 40\nc_y = 40\nc_ydot = 40\nlambda_y = 40\n"
        "c_z = 40\nc_zdot = 40\nlambda_z = 40\n"
    )
    out = tmp_path / "run"
    code = main(
        ["fly", "t3_1_hover", "--on-truth", "--gains", str(gains), "--duration", "10", "-q", "-o", str(out)]
    )
    err = capsys.readouterr().err.strip()
    assert code == 1 and len(err.splitlines()) == 1 and "diverged at " in err, err
    assert (out / "flight.parquet").is_file() and "diverged" in json.loads((out / "metrics.json").read_text())


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["fly", "no_such_scenario", "--on-truth"], "no_such_scenario"),
    ],
)
def test_bad_input_is_one_line(
    argv: list[str], needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main([*argv, "-o", str(tmp_path / "run")])
    err = capsys.readouterr().err.strip()
    assert code == 1 and len(err.splitlines()) == 1 and needle in err, err
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["fly", "t3_1_hover", "--filter", "kalmanx"], "argument --filter: unknown filter 'kalmanx'"),
        (["fly", "t3_1_hover", "--oosm", "sometimes"], "argument --oosm: unknown delay strategy 'sometimes'"),
    ],
)
def test_an_unknown_name_is_a_usage_error(
    argv: list[str], needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main([*argv, "-o", str(tmp_path / "run")])
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ": error:" in ln]
    assert exit_info.value.code == 2 and len(lines) == 1 and needle in lines[0], lines
    assert not (tmp_path / "run").exists()


def test_the_settling_time_recomputes_from_the_flight(tmp_path: Path) -> None:
    text = (Path(__file__).parents[2] / "estwork" / "sim" / "scenarios" / "t3_2_wind.toml").read_text()
    text = text.replace('name = "t3_2_wind"', 'name = "early_wind"').replace(
        "duration_s = 70.0", "duration_s = 14.0"
    )
    text = text.replace("gust_start_s = 40.0", "gust_start_s = 3.0").replace(
        "gust_force_n = 2.0", "gust_force_n = 4.0"
    )
    scenario = tmp_path / "early_wind.toml"
    scenario.write_text(text)
    out = tmp_path / "run"
    assert main(["fly", str(scenario), "--on-truth", "--gains", "t3_2_wind", "-q", "-o", str(out)]) == 0
    flight = pd.read_parquet(out / "flight.parquet")
    m = json.loads((out / "metrics.json").read_text())
    t_s = (flight.index.to_numpy() - flight.index[0]) * 1e-9
    err = np.linalg.norm(
        flight[["px", "py", "pz"]].to_numpy() - flight[["ref_px", "ref_py", "ref_pz"]].to_numpy(), axis=1
    )
    settled_at = 3.0  # walk back from the end to the last sample outside the 5 cm band
    for i in range(len(t_s) - 1, -1, -1):
        if t_s[i] < 3.0:
            break
        if err[i] >= 0.05:
            settled_at = t_s[i + 1]
            break
    assert err.max() >= 0.05  # the wind does push it out of the band
    assert m["settling_time_s"] == pytest.approx(settled_at - 3.0, abs=1e-9)
    assert "seed_scores" not in m


def _early_gust(tmp_path: Path) -> Path:
    """A 12 s flight with a 4 N gust from 4 s to 5 s (short enough for a test)."""
    text = (Path(__file__).parents[2] / "estwork" / "sim" / "scenarios" / "t3_3_gust.toml").read_text()
    text = text.replace('name = "t3_3_gust"', 'name = "early_gust"').replace(
        "duration_s = 70.0", "duration_s = 12.0"
    )
    text = text.replace("gust_start_s = 40.0", "gust_start_s = 4.0").replace(
        "gust_duration_s = 2.0", "gust_duration_s = 1.0"
    )
    scenario = tmp_path / "early_gust.toml"
    scenario.write_text(text.replace("gust_force_n = 5.0", "gust_force_n = 4.0"))
    return scenario


def test_fly_from_a_flight_reflies_its_reference_and_wind_with_the_estimator_in_the_loop(
    tmp_path: Path,
) -> None:
    first, again, on_est = tmp_path / "first", tmp_path / "again", tmp_path / "on_est"
    assert main(["fly", str(_early_gust(tmp_path)), "--on-truth", "--seed", "5", "-q", "-o", str(first)]) == 0
    assert main(["fly", "--from", str(first), "--on-truth", "-q", "-o", str(again)]) == 0
    a, b = pd.read_parquet(first / "flight.parquet"), pd.read_parquet(again / "flight.parquet")
    pd.testing.assert_frame_equal(a, b)  # the same scenario and seed on truth: the same flight
    log = first / "log"  # the recorded log names its scenario too
    assert (
        main(["fly", "--from", str(log), "--filter", "ekf", "--oosm", "reprocess", "-q", "-o", str(on_est)])
        == 0
    )
    c = pd.read_parquet(on_est / "flight.parquet")
    wind_ref = ["ref_px", "ref_py", "ref_pz", "fx", "fy", "fz"]
    pd.testing.assert_frame_equal(a[wind_ref], c[wind_ref])
    assert np.abs(c["fx"].to_numpy()).max() > 2.0  # the gust is there
    assert (on_est / "scenario.toml").read_text() == (first / "scenario.toml").read_text()
    cfg = tomllib.loads((on_est / "config.toml").read_text())
    assert cfg["from"] == str(log) and cfg["seed"] == 5 and cfg["filter"] == "ekf"
    assert not np.array_equal(a[["px", "py"]].to_numpy(), c[["px", "py"]].to_numpy())  # flown on the estimate


def test_a_log_naming_only_a_shipped_scenario_reflies_that_scenario_with_its_seed() -> None:
    from estwork.errors import DataError
    from estwork.io.log import Log, LogMeta
    from estwork.sim.scenario import scenario_of_log

    log = Log(pd.DataFrame(), pd.DataFrame(), meta=LogMeta(extra={"scenario": "t3_2_wind", "seed": 7}))
    sc = scenario_of_log(log, "old.bag")
    assert sc.name == "t3_2_wind" and sc.seed == 7 and sc.wind == load_scenario("t3_2_wind").wind
    with pytest.raises(DataError, match="records no scenario"):
        scenario_of_log(Log(pd.DataFrame(), pd.DataFrame()), "real.bag")


def _c3_tuning_with_pose_std(tmp_path: Path, std_m: float) -> Path:
    text = (Path(__file__).parents[2] / "estwork" / "filters" / "tunings" / "euroc_c3_sim.toml").read_text()
    assert "position_std_m = 0.01\n" in text
    path = tmp_path / f"pose_std_{std_m:g}.toml"
    path.write_text(text.replace("position_std_m = 0.01\n", f"position_std_m = {std_m!r}\n"))
    return path


def test_a_filter_trusting_the_pose_100_times_too_much_flies_worse_and_does_not_crash(
    flights: dict[str, Path], tmp_path: Path
) -> None:
    out = tmp_path / "mistuned"
    config = _c3_tuning_with_pose_std(tmp_path, 0.001)  # pose variance 100× too small
    argv = ["fly", "t3_1_hover", "--duration", "15", "--filter", "ekf", "--oosm", "reprocess", "-q"]
    assert main([*argv, "--config", str(config), "-o", str(out)]) == 0
    bad = json.loads((out / "metrics.json").read_text())
    good = json.loads((flights["ekf"] / "metrics.json").read_text())
    assert "diverged" not in bad
    # the estimate it flies on jitters with every pose: the rates score degrades
    assert bad["angular_velocity_rms_radps"] > 1.5 * good["angular_velocity_rms_radps"]
    assert bad["estimation"]["nis_mean"] > 10 * good["estimation"]["nis_mean"]  # the mistuning shows
    assert bad["position_rms_m"] < 0.1  # worse, still a hover


def test_a_filter_that_stops_predicting_the_pose_ends_the_flight_with_a_message_and_its_data(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "lost"
    config = _c3_tuning_with_pose_std(tmp_path, 0.0001)  # pose std 100× too small: NIS ≈ 10⁴ per update
    argv = ["fly", "t3_1_hover", "--duration", "15", "--filter", "ekf", "--oosm", "reprocess", "-q"]
    code = main([*argv, "--config", str(config), "-o", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 1 and len(err.splitlines()) == 1, err
    assert "diverged at " in err and "estimator" in err and "innovations in a row" in err
    m = json.loads((out / "metrics.json").read_text())
    assert (
        m["diverged"].startswith("at ")
        and (out / "flight.parquet").is_file()
        and (out / "report.html").is_file()
    )
    assert (out / "estimates.parquet").is_file()


def test_several_seeds_give_each_flight_and_the_mean_and_worst_of_each_score(tmp_path: Path) -> None:
    out = tmp_path / "seeds"
    argv = ["fly", "t3_1_hover", "--on-truth", "--duration", "11", "--seed", "3", "--seeds", "2"]
    assert main([*argv, "-q", "-o", str(out)]) == 0
    summary = json.loads((out / "metrics.json").read_text())
    assert summary["seeds"] == [3, 4] and summary["mode"] == "truth"
    per = []
    for s in (3, 4):
        flight = pd.read_parquet(out / f"seed-{s}" / "flight.parquet")
        per.append(_recomputed(flight))
        cfg = tomllib.loads((out / f"seed-{s}" / "config.toml").read_text())
        assert cfg["seed"] == s
    assert per[0] != per[1]  # different noise
    for i, key in enumerate(("position_rms_m", "angular_velocity_rms_radps")):
        values = [p[i] for p in per]
        assert summary[f"{key}_mean"] == pytest.approx(np.mean(values), rel=1e-12)
        assert summary[f"{key}_worst"] == pytest.approx(max(values), rel=1e-12)
        assert summary["scores"][key]["worst"] == summary[f"{key}_worst"]
        assert summary["per_seed"]["3"][key] == pytest.approx(values[0], rel=1e-12)
    assert summary["settling_time_s_mean"] is None  # still air


def test_compare_over_flight_folders_tabulates_their_scores(
    flights: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "table"
    assert main(["compare", str(flights["ekf"]), str(flights["truth"]), "-o", str(out), "-q"]) == 0
    table = pd.read_csv(out / "results.csv")
    assert list(table["loop"]) == ["ekf/reprocess", "truth"]
    for name, row in zip(("ekf", "truth"), table.itertuples(), strict=True):
        m = json.loads((flights[name] / "metrics.json").read_text())
        assert row.position_rms_m == pytest.approx(m["position_rms_m"], rel=1e-12)
        assert row.angular_velocity_rms_radps == pytest.approx(m["angular_velocity_rms_radps"], rel=1e-12)
    md = (out / "results.md").read_text()
    assert "| t3_1_hover | (seed team) | — | 0.0270 | 0.0140 |" in md and md in capsys.readouterr().out


def test_a_flight_on_truth_says_that_the_filter_it_was_given_is_not_used(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "fly"
    argv = ["fly", "t3_1_hover", "--on-truth", "--filt", "eskf", "--duration", "10", "-q", "-o", str(out)]
    assert main(argv) == 0  # an abbreviated option counts as well
    err = capsys.readouterr().err
    assert "estwork: warning: --on-truth flies the position loop on the true state: --filter not used" in err
    assert main(["fly", "t3_1_hover", "--on-truth", "--duration", "10", "-q", "-o", str(out), "--force"]) == 0
    assert "not used" not in capsys.readouterr().err


def test_a_flight_that_never_settles_is_told_from_one_without_a_disturbance(
    flights: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cut"  # the gust blows from 40 s to 42 s: at 41 s the vehicle is still off
    assert main(["fly", "t3_3_gust", "--on-truth", "--duration", "41", "-q", "-o", str(out)]) == 0
    line = capsys.readouterr().out
    m = json.loads((out / "metrics.json").read_text())
    assert m["settling_time_s"] is None and m["settled"] is False and m["final_position_error_m"] > 0.05
    never = f"never ({m['final_position_error_m']:.2f} m off at the end)"
    assert f"settling {never}" in line and never in (out / "report.html").read_text()
    still = json.loads((flights["truth"] / "metrics.json").read_text())
    assert still["settling_time_s"] is None and still["settled"] is None
    table = tmp_path / "table"
    assert main(["compare", str(out), str(flights["truth"]), "-q", "-o", str(table)]) == 0
    md = (table / "results.md").read_text()
    assert f"| t3_3_gust | truth | {never} |" in md and "| t3_1_hover | truth | — |" in md


def test_several_seeds_that_never_settle_say_so_in_the_summary_and_the_table(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "seeds"
    argv = ["fly", "t3_3_gust", "--on-truth", "--duration", "41", "--seeds", "2", "-q", "-o", str(out)]
    assert main(argv) == 0
    lines = capsys.readouterr().out.splitlines()
    summary = json.loads((out / "metrics.json").read_text())
    assert summary["settling_time_s_mean"] is None and len(summary["unsettled"]) == 2
    assert all("settling never (" in ln for ln in lines if " seeds, " in ln), lines
    assert main(["compare", str(out), "-q", "-o", str(tmp_path / "table")]) == 0
    assert "| never (" in (tmp_path / "table" / "results.md").read_text()


def test_a_flight_that_is_not_the_task_is_never_a_win_over_the_seed_team(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "short"  # ends before the gust: a calm hover scored against the gust's figures
    assert main(["fly", "t3_3_gust", "--on-truth", "--duration", "39", "-q", "-o", str(out)]) == 0
    line = capsys.readouterr().out
    m = json.loads((out / "metrics.json").read_text())
    assert m["position_rms_m"] < SEED_SCORES["t3_3_gust"].position_rms_m  # it would look like a win
    assert m["contest_task"] is False and "duration_s 39, the task's 70" in m["seed_scores_note"]
    assert m["seed_scores_note"] in line
    report = (out / "report.html").read_text()
    assert "not compared" in report and "yes" not in report.split("id=scores>")[1].split("</table>")[0]
    table = tmp_path / "table"
    assert main(["compare", str(out), "-q", "-o", str(table)]) == 0
    row = (table / "results.md").read_text().splitlines()[-1]
    assert "**" not in row and "not the contest task" in row, row


def test_only_a_changed_noise_seed_or_controller_keeps_a_flight_the_contest_task() -> None:
    from estwork.control.params import ControllerParams
    from estwork.sim.scenario import task_difference

    task = load_scenario("t3_3_gust")
    assert task_difference(replace(task, seed=7, controller=ControllerParams(c_x=1.0))) is None
    assert task_difference(replace(task, duration_s=39.0)) == "duration_s 39, the task's 70"
    assert task_difference(replace(task, name="my_gust", duration_s=39.0)) is None  # no contest task


def test_a_gust_that_starts_after_the_flight_ends_is_a_warning(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scenario = tmp_path / "late.toml"
    scenario.write_text(
        'name = "late"\nduration_s = 10.0\n'
        "[wind]\ngust_force_n = 3.0\ngust_start_s = 100.0\ngust_duration_s = 2.0\n"
    )
    assert main(["fly", str(scenario), "--on-truth", "-q", "-o", str(tmp_path / "run")]) == 0
    err = capsys.readouterr().err
    assert "estwork: warning: [wind] gust_start_s = 100 s" in err and "10 s flight" in err, err


def test_a_vehicle_its_rotors_cannot_lift_is_one_line_at_load(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scenario = tmp_path / "heavy.toml"
    scenario.write_text('name = "heavy"\nduration_s = 10.0\n[vehicle]\nmass_kg = 5.0\n')
    code = main(["fly", str(scenario), "--on-truth", "-q", "-o", str(tmp_path / "run")])
    err = capsys.readouterr().err.strip()
    assert code == 1 and len(err.splitlines()) == 1, err
    assert "mass_kg = 5 needs 49.05 N" in err and "36.02 N" in err and "heavy.toml" in err, err
    assert not (tmp_path / "run").exists()


def _strong_gust(tmp_path: Path, gust_s: float, duration_s: float) -> Path:
    """A 12 N gust from 2 s: more than the tilt limit of 0.5 rad can hold against."""
    text = (Path(__file__).parents[2] / "estwork" / "sim" / "scenarios" / "t3_3_gust.toml").read_text()
    text = text.replace('name = "t3_3_gust"', 'name = "strong_gust"').replace(
        "duration_s = 70.0", f"duration_s = {duration_s}"
    )
    text = text.replace("gust_start_s = 40.0", "gust_start_s = 2.0").replace(
        "gust_duration_s = 2.0", f"gust_duration_s = {gust_s}"
    )
    scenario = tmp_path / "strong_gust.toml"
    scenario.write_text(text.replace("gust_force_n = 5.0", "gust_force_n = 12.0"))
    return scenario


def test_the_time_at_the_tilt_limit_is_in_the_metrics_and_the_summary(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    argv = ["fly", str(_strong_gust(tmp_path, 2.0, 12.0)), "--on-truth", "--gains", "t3_3_gust", "-q"]
    assert main([*argv, "-o", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    flight = pd.read_parquet(out / "flight.parquet")
    tilted = np.max(np.abs(flight[["roll_cmd", "pitch_cmd"]].fillna(0.0).to_numpy()), axis=1) >= 0.5 - 1e-9
    assert m["tilt_limit_s"] == pytest.approx(0.01 * tilted.sum()) and m["tilt_limit_s"] > 0.5
    assert m["rotor_speed_limit_s"] == 0.0 and m["rotor_speed_limit_from_s"] is None
    assert f"at the tilt limit {m['tilt_limit_s']:.2f} s from {m['tilt_limit_from_s']:.2f} s" in (
        capsys.readouterr().out
    )


def test_a_flight_that_diverges_at_the_tilt_limit_says_so(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    argv = ["fly", str(_strong_gust(tmp_path, 20.0, 20.0)), "--on-truth", "--gains", "t3_3_gust", "-q"]
    assert main([*argv, "-o", str(out)]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "diverged at " in err and "at the tilt limit" in err, err
    assert "at the tilt limit" in json.loads((out / "metrics.json").read_text())["diverged"]
