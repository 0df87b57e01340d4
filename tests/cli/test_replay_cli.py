"""``estwork replay``: the run folder, its metrics and config, and errors."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pandas as pd
import pytest

from estwork.cli import main
from estwork.io import Log, save
from tests.conftest import exploding_filter

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


@pytest.fixture
def bag(flight: Log, tmp_path: Path) -> Path:
    return save(flight, tmp_path / "f.bag", format="ros1")


def test_replay_writes_the_run_folder(bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    code = main(
        [
            "replay",
            str(bag),
            "--filter",
            "eskf",
            "--oosm",
            "reprocess",
            "--init",
            "truth",
            "--lever-arm",
            "0.03,-0.07,0.1",
            "-o",
            str(out),
            "--quiet",
        ]
    )
    assert code == 0, capsys.readouterr().err
    for name in (
        "config.toml",
        "estimates.parquet",
        "innovations.parquet",
        "estimate.tum",
        "metrics.json",
        "estimates_filtered.parquet",
    ):
        assert (out / name).is_file(), name
    m = json.loads((out / "metrics.json").read_text())
    for key in (
        "position_rmse_m",
        "velocity_rmse_mps",
        "ate_m",
        "nees_mean",
        "nees_in_band_fraction",
        "nis_mean",
        "nis_in_band_fraction",
        "updates_applied",
        "updates_gated",
        "updates_too_late",
        "imu_steps",
        "wall_s",
        "imu_steps_per_s",
    ):
        assert key in m, key
    assert m["position_rmse_m"] < 0.02
    assert m["updates_applied"] == 200  # every pose of the 10 s flight
    cfg = tomllib.loads((out / "config.toml").read_text())
    assert cfg["filter"] == "eskf" and cfg["oosm"] == "reprocess" and cfg["init"] == "truth"
    assert cfg["tuning"]["lever_arm_m"] == [0.03, -0.07, 0.1]
    states = pd.read_parquet(out / "estimates.parquet")
    assert list(states.columns[:6]) == ["px", "py", "pz", "vx", "vy", "vz"]
    assert states.index.name == "t_ns"
    tum = (out / "estimate.tum").read_text().splitlines()
    assert tum[0].startswith("#") and len(tum) == len(states) + 1


def test_the_saved_config_replays_to_the_same_result(bag: Path, tmp_path: Path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["replay", str(bag), "--filter", "ekf", "--oosm", "naive", "-o", str(a), "--quiet"]) == 0
    cfg = tomllib.loads((a / "config.toml").read_text())
    from estwork.config import dump_toml

    (tmp_path / "t.toml").write_text(dump_toml(cfg["tuning"]))
    assert (
        main(
            [
                "replay",
                str(bag),
                "--filter",
                "ekf",
                "--oosm",
                "naive",
                "--config",
                str(tmp_path / "t.toml"),
                "-o",
                str(b),
                "--quiet",
            ]
        )
        == 0
    )
    pd.testing.assert_frame_equal(
        pd.read_parquet(a / "estimates.parquet"), pd.read_parquet(b / "estimates.parquet")
    )


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (
            ["--filter", "kalman"],
            ["argument --filter", "unknown filter 'kalman'", "ekf, ekf-lever", "ukf-eskf"],
        ),
        (
            ["--filter", "eskf", "--oosm", "later"],
            ["argument --oosm", "unknown delay strategy 'later'", "reprocess"],
        ),
    ],
)
def test_bad_names_list_the_valid_ones_before_the_log_is_read(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], words: list[str]
) -> None:
    with pytest.raises(SystemExit) as exit_info:  # the log does not exist: it is never opened
        main(["replay", str(tmp_path / "missing.bag"), *args, "-o", str(tmp_path / "r")])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ": error:" in ln]
    assert len(lines) == 1 and all(w in lines[0] for w in words), err
    assert not (tmp_path / "r").exists()


def test_an_unknown_tuning_key_is_named(
    bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "t.toml").write_text("[process]\naccel_noise = 1\n")
    assert (
        main(
            [
                "replay",
                str(bag),
                "--filter",
                "eskf",
                "--config",
                str(tmp_path / "t.toml"),
                "-o",
                str(tmp_path / "r"),
            ]
        )
        == 1
    )
    assert "Unknown key 'process.accel_noise'" in capsys.readouterr().err


def test_orientation_filter_on_a_log_without_orientation(
    flight: Log, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = save(flight, tmp_path / "e", format="euroc")
    imu_csv = folder / "mav0" / "imu0" / "data.csv"
    frame = pd.read_csv(imu_csv)
    frame[frame.columns[:7]].to_csv(imu_csv, index=False)  # drop the orientation and arrival columns
    assert main(["replay", str(folder), "--filter", "ukf", "-o", str(tmp_path / "r")]) == 1
    assert "use eskf or ukf-eskf" in capsys.readouterr().err


def test_a_diverging_replay_keeps_what_it_estimated(
    bag: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:

    import estwork.filters

    def exploding(name: str, tuning: object = None) -> object:
        del name, tuning
        return exploding_filter()

    monkeypatch.setattr(estwork.filters, "make_filter", exploding)
    (tmp_path / "t.toml").write_text("[initial]\nx0 = [1, 1, 1, 1, 1, 1]\np0_var = [1, 1, 1, 1, 1, 1]\n")
    out = tmp_path / "run"
    code = main(
        [
            "replay",
            str(bag),
            "--filter",
            "eskf",
            "--oosm",
            "naive",
            "--config",
            str(tmp_path / "t.toml"),
            "-o",
            str(out),
            "-q",
        ]
    )
    assert code == 1
    err = capsys.readouterr().err
    assert "estwork: error: filter 'exploder'" in err and "step" in err and "t_ns" in err
    m = json.loads((out / "metrics.json").read_text())
    assert "diverged" in m
    assert len(pd.read_parquet(out / "estimates.parquet")) > 10


def test_the_backend_flag_is_recorded_and_fast_gives_the_filterpy_metrics(bag: Path, tmp_path: Path) -> None:
    metrics = {}
    for backend in ("filterpy", "fast"):
        out = tmp_path / backend
        args = ["replay", str(bag), "--filter", "eskf", "--oosm", "reprocess", "--init", "truth"]
        assert main([*args, "--backend", backend, "-o", str(out), "--quiet"]) == 0
        config = tomllib.loads((out / "config.toml").read_text())
        assert config["backend"] == backend
        metrics[backend] = json.loads((out / "metrics.json").read_text())
        assert metrics[backend]["backend_used"] == backend  # what ran, not only what was asked
    for key in ("position_rmse_m", "velocity_rmse_mps", "updates_applied", "reprocessed_steps"):
        assert metrics["fast"][key] == pytest.approx(metrics["filterpy"][key], rel=1e-9, abs=1e-12), key


def test_the_default_backend_is_filterpy(bag: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert main(["replay", str(bag), "--filter", "ekf", "--oosm", "naive", "-o", str(out), "--quiet"]) == 0
    assert tomllib.loads((out / "config.toml").read_text())["backend"] == "filterpy"
    assert json.loads((out / "metrics.json").read_text())["backend_used"] == "filterpy"


@pytest.mark.parametrize(("filter_name", "ran"), [("eskf", "fast"), ("ekf-lever", "filterpy")])
def test_auto_records_the_backend_it_picked(bag: Path, tmp_path: Path, filter_name: str, ran: str) -> None:
    """``--backend auto`` runs a kernel where one exists and says which ran in ``metrics.json``."""
    out = tmp_path / "run"
    args = ["replay", str(bag), "--filter", filter_name, "--oosm", "naive", "--backend", "auto"]
    assert main([*args, "-o", str(out), "--quiet"]) == 0
    assert tomllib.loads((out / "config.toml").read_text())["backend"] == "auto"
    assert json.loads((out / "metrics.json").read_text())["backend_used"] == ran


def test_the_first_fast_replay_on_a_terminal_says_that_the_kernel_compiles_once(
    bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr("estwork.cli.progress_enabled", lambda _args: True)  # as on a terminal
    args = ["replay", str(bag), "--filter", "ekf", "--oosm", "naive", "--backend", "fast"]
    assert main([*args, "-o", str(tmp_path / "a")]) == 0
    first = capsys.readouterr().err
    assert "first run of the compiled ekf/naive kernel here: numba compiles it now" in first
    assert main([*args, "-o", str(tmp_path / "b")]) == 0
    assert "numba compiles" not in capsys.readouterr().err  # said once per machine
    assert main([*args[:-2], "--backend", "filterpy", "--oosm", "drop", "-o", str(tmp_path / "c")]) == 0
    assert "numba compiles" not in capsys.readouterr().err  # no kernel runs


def test_the_first_horizon_replay_on_a_terminal_says_that_its_covariance_window_compiles_once(
    bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """horizon runs compiled code with the filterpy filters too: its first use per filter is said once."""
    monkeypatch.setattr("estwork.cli.progress_enabled", lambda _args: True)  # as on a terminal
    args = ["replay", str(bag), "--filter", "ekf", "--oosm", "horizon", "--init", "truth"]
    assert main([*args, "-o", str(tmp_path / "a")]) == 0
    said = "first run of horizon's compiled covariance window for ekf here: numba compiles it now"
    assert said in capsys.readouterr().err
    assert main([*args, "-o", str(tmp_path / "b")]) == 0
    assert "numba compiles" not in capsys.readouterr().err  # said once per machine and filter
    assert main([*args[:3], "eskf", *args[4:], "-o", str(tmp_path / "c")]) == 0
    assert (
        "horizon's compiled covariance window for eskf" in capsys.readouterr().err
    )  # another specialisation
    assert main([*args[:5], "reprocess", *args[6:], "-o", str(tmp_path / "d")]) == 0
    assert "numba compiles" not in capsys.readouterr().err  # reprocess on filterpy compiles nothing


def test_a_quiet_fast_replay_says_nothing_of_compiling(
    bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["replay", str(bag), "--filter", "eskf", "--oosm", "naive", "--backend", "fast", "--quiet"]
    assert main([*args, "-o", str(tmp_path / "a")]) == 0
    assert capsys.readouterr().err == ""
