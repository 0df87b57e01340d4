"""``estwork info`` through ``main`` and as a console script."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from estwork.cli import main
from estwork.io import Log, save


def test_info_table_lists_streams_counts_rates_and_delays(
    flight: Log, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = save(flight, tmp_path / "f.bag", format="ros1")
    assert main(["info", str(bag)]) == 0
    out = capsys.readouterr().out
    lines = {ln.split()[0]: ln.split() for ln in out.splitlines() if ln.startswith("/")}
    imu = lines["/imu"]
    assert imu[1] == "sensor_msgs/Imu" and imu[2] == "imu+q" and imu[3] == str(len(flight.imu))
    assert float(imu[4]) == pytest.approx(200.0)
    pose = lines["/pose"]
    assert pose[3] == str(len(flight.pose)) and float(pose[4]) == pytest.approx(20.0)
    assert float(pose[8]) == pytest.approx(100.0) and float(pose[9]) == pytest.approx(100.0)  # ms
    assert "truth: yes (/ground_truth/odometry)" in out
    assert "frame ids: body, imu, sensor, world" in out  # sensor: child of the extrinsic
    assert "selected: imu /imu" in out


def test_info_on_euroc_reports_unknown_delays_and_lever_arm(
    flight: Log, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = save(flight, tmp_path / "e", format="euroc")
    assert main(["info", str(folder)]) == 0
    out = capsys.readouterr().out
    assert "vicon0" in out and "state_groundtruth_estimate0" in out
    assert "p_bs = [0.03, -0.07, 0.1] m" in out


def test_console_script_is_quiet_when_piped(flight: Log, tmp_path: Path) -> None:
    bag = save(flight, tmp_path / "f.bag", format="ros1")
    proc = subprocess.run(
        [sys.executable, "-m", "estwork", "info", str(bag), "--no-cache"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0
    assert proc.stderr == ""  # no progress bar when stderr is not a terminal
    assert "/imu" in proc.stdout


def test_progress_bar_shows_on_a_terminal_and_not_under_quiet(
    flight: Log, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = save(flight, tmp_path / "f.bag", format="ros1")
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    assert main(["info", str(bag), "--no-cache"]) == 0
    assert "msg" in capsys.readouterr().err
    assert main(["info", str(bag), "--no-cache", "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def test_usage_errors_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["info"])
    assert exc.value.code == 2
    with pytest.raises(SystemExit):
        main(["frobnicate"])
    capsys.readouterr()
