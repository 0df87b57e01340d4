"""Run folders: atomic with a marker, compensated twins, innovation covariance, read back."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from estwork.cli import main
from estwork.errors import DataError
from estwork.eval.metrics import filtered_key
from estwork.io import Log, save
from estwork.outputs import MARKER, is_complete, read_marker
from estwork.replay.rundir import REQUIRED_FILES, read_run

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


@pytest.fixture(scope="module")
def run_dir(flight: Log, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One eskf/reprocess run folder written by the CLI."""
    base = tmp_path_factory.mktemp("rundir")
    bag = save(flight, base / "f.bag", format="ros1")
    out = base / "run"
    argv = [
        "replay",
        str(bag),
        "--filter",
        "eskf",
        "--oosm",
        "reprocess",
        "--init",
        "truth",
        "-o",
        str(out),
        "-q",
    ]
    assert main(argv) == 0
    return out


def test_filtered_key_puts_the_twin_before_the_unit() -> None:
    assert filtered_key("position_rmse_m") == "position_rmse_filtered_m"
    assert filtered_key("velocity_rmse_xyz_mps") == "velocity_rmse_xyz_filtered_mps"
    assert filtered_key("bias_accel_rmse_mps2") == "bias_accel_rmse_filtered_mps2"
    assert filtered_key("nees_mean") == "nees_mean_filtered"


def test_a_reprocess_run_folder_is_complete_with_every_file(run_dir: Path) -> None:
    for name in (
        *REQUIRED_FILES,
        "estimates_filtered.parquet",
        "estimate_filtered.tum",
        "truth_at_estimates.parquet",
    ):
        assert (run_dir / name).is_file(), name
    assert is_complete(run_dir, "run")
    marker = read_marker(run_dir)
    assert marker is not None
    assert (marker["filter"], marker["oosm"]) == ("eskf", "reprocess")
    assert marker["log"].endswith("f.bag")
    assert not [p for p in run_dir.parent.iterdir() if p.name.startswith(".run.tmp")]


def test_config_holds_the_command_line(run_dir: Path) -> None:
    cfg = tomllib.loads((run_dir / "config.toml").read_text())
    assert cfg["command"].startswith("estwork replay ")
    assert "--filter eskf --oosm reprocess" in cfg["command"]


def test_every_online_accuracy_metric_has_its_filtered_twin(run_dir: Path) -> None:
    m = json.loads((run_dir / "metrics.json").read_text())
    online = [
        "position_rmse_m",
        "position_rmse_xyz_m",
        "velocity_rmse_mps",
        "attitude_rmse_deg",
        "bias_accel_rmse_mps2",
        "bias_gyro_rmse_radps",
        "ate_m",
        "ate_se3_rmse_m",
        "rpe_1s_trans_rmse_m",
        "rpe_1s_rot_rmse_deg",
        "nees_mean",
        "nees_in_band_fraction",
        "nees_p_mean",
        "nees_th_in_band_fraction",
        "nees_full_mean",
    ]
    for key in online:
        assert key in m, key
        assert filtered_key(key) in m, filtered_key(key)
    for key in ("nis_mean", "nis_in_band_fraction", "innovation_acf_in_band_fraction", "wall_s", "imu_steps"):
        assert key in m, key
    assert len(m["position_rmse_xyz_m"]) == 3
    assert m["ate_m"] == pytest.approx(m["ate_se3_rmse_m"])
    # the compensated estimate sees every measurement at its stamp: not worse than the online one
    assert m["position_rmse_filtered_m"] < m["position_rmse_m"]


def test_estimate_filtered_tum_holds_the_compensated_states(run_dir: Path) -> None:
    filtered = pd.read_parquet(run_dir / "estimates_filtered.parquet")
    rows = np.loadtxt(run_dir / "estimate_filtered.tum")
    assert rows.shape == (len(filtered), 8)
    np.testing.assert_allclose(rows[:, 1:4], filtered[["px", "py", "pz"]].to_numpy(), atol=1e-9)


def test_innovations_carry_the_diagonal_and_log_determinant_of_s(run_dir: Path) -> None:
    inn = pd.read_parquet(run_dir / "innovations.parquet")
    k = int(inn["dim"].iloc[0])
    var = inn[[f"var_nu_{j}" for j in range(k)]].to_numpy()
    assert np.all(var > 0)
    assert inn[[f"var_nu_{j}" for j in range(k, 6)]].isna().all().all()
    # det S ≥ ... ≤ product of the diagonal (Hadamard), equal for a diagonal S
    assert np.all(inn["logdet_S"].to_numpy() <= np.log(var).sum(axis=1) + 1e-9)
    assert np.isfinite(inn["logdet_S"]).all()


def test_read_run_returns_the_frames(run_dir: Path) -> None:
    run = read_run(run_dir)
    assert run.label == "eskf/reprocess"
    assert run.filtered is not None and run.truth_at is not None
    assert len(run.truth_at) == len(run.states)


def test_read_run_names_the_missing_file(run_dir: Path, tmp_path: Path) -> None:
    import shutil

    broken = tmp_path / "broken"
    shutil.copytree(run_dir, broken)
    (broken / "innovations.parquet").unlink()
    with pytest.raises(DataError, match=r"broken.*missing innovations\.parquet"):
        read_run(broken)


def test_read_run_refuses_a_folder_without_the_complete_marker(run_dir: Path, tmp_path: Path) -> None:
    import shutil

    broken = tmp_path / "half"
    shutil.copytree(run_dir, broken)
    (broken / MARKER).unlink()
    with pytest.raises(DataError, match=r"half.*not a complete run"):
        read_run(broken)


def test_replay_refuses_an_output_inside_its_input(
    flight: Log, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "euroc"
    log = save(flight, folder, format="euroc")
    code = main(["replay", str(log), "--filter", "ekf", "--oosm", "naive", "-o", str(folder / "run"), "-q"])
    assert code == 1
    assert "inside the input" in capsys.readouterr().err
    assert not (folder / "run").exists()


def test_force_replaces_a_run_folder_but_nothing_else(
    run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = run_dir.parent / "f.bag"
    other = tmp_path / "mine"
    other.mkdir()
    (other / "notes.txt").write_text("keep")
    argv = ["replay", str(bag), "--filter", "ekf", "--oosm", "naive", "-q", "--force", "-o"]
    assert main([*argv, str(other)]) == 1
    assert "did not write" in capsys.readouterr().err
    assert (other / "notes.txt").read_text() == "keep"
    target = tmp_path / "again"
    assert main([*argv[:-2], "-o", str(target)]) == 0
    assert main([*argv[:-2], "-o", str(target)]) == 1  # exists, no --force
    assert "pass --force" in capsys.readouterr().err
    assert main([*argv, str(target)]) == 0
    assert is_complete(target, "run")


def test_tum_of_states_without_attitude_has_the_identity_orientation(tmp_path: Path) -> None:
    from estwork.replay.rundir import _tum

    t_ns = np.array([10, 20, 30], dtype=np.int64) * 1_000_000_000 + 5
    states = pd.DataFrame(
        {"px": [1.0, 2.0, 3.0], "py": [0.5, -0.25, 0.125], "pz": [-1.0, 0.0, 1e-9], "vx": [0.0, 0.0, 0.0]},
        index=pd.Index(t_ns, name="t_ns"),
    )
    _tum(tmp_path / "e.tum", states)
    lines = (tmp_path / "e.tum").read_text().splitlines()
    assert lines[0] == "# t px py pz qx qy qz qw"
    assert lines[1:] == [
        "10.000000005 1.0 0.5 -1.0 0.0 0.0 0.0 1.0",
        "20.000000005 2.0 -0.25 0.0 0.0 0.0 0.0 1.0",
        "30.000000005 3.0 0.125 1e-09 0.0 0.0 0.0 1.0",
    ]


def test_the_tum_files_of_a_filter_without_attitude_carry_the_attitude_it_took_as_input(
    flight: Log, tmp_path: Path
) -> None:
    """The ekf takes R_wb from the IMU's orientation output: that is its trajectory's attitude (for evo)."""
    bag = save(flight, tmp_path / "f.bag", format="ros1")
    out = tmp_path / "run"
    argv = ["replay", str(bag), "--filter", "ekf", "--oosm", "reprocess", "--init", "truth", "-o", str(out)]
    assert main([*argv, "--quiet"]) == 0
    imu_q = flight.imu[["qx", "qy", "qz", "qw"]]
    for name in ("estimate.tum", "estimate_filtered.tum"):
        lines = [line.split() for line in (out / name).read_text().splitlines() if not line.startswith("#")]
        seconds, _, nanos = zip(*(line[0].partition(".") for line in lines), strict=True)
        t_ns = np.array([int(s) * 10**9 + int(n.ljust(9, "0")) for s, n in zip(seconds, nanos, strict=True)])
        q = np.array([[float(v) for v in line[4:]] for line in lines])
        want = imu_q.reindex(t_ns).to_numpy()
        assert np.isfinite(want).all() and len(lines) > 100
        np.testing.assert_allclose(q, want, atol=1e-12, err_msg=name)
        assert np.ptp(q, axis=0).max() > 0.01  # the attitude changes along the flight
