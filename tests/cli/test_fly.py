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
from estwork.cli.fly import MAX_POSITION_ERROR_M, default_gains, divergence_check
from estwork.control.gain_files import load_gains
from estwork.control.scores import SEED_SCORES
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
        (["fly", "t3_1_hover", "--filter", "kalmanx"], "kalmanx"),
        (["fly", "t3_1_hover", "--oosm", "sometimes"], "sometimes"),
    ],
)
def test_bad_input_is_one_line(
    argv: list[str], needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main([*argv, "-o", str(tmp_path / "run")])
    err = capsys.readouterr().err.strip()
    assert code == 1 and len(err.splitlines()) == 1 and needle in err, err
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
