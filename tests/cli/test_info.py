"""``estwork info`` through ``main`` and as a console script."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import pytest

import estwork
from estwork.cli import main
from estwork.io import Log, save
from tests.conftest import ARRIVAL_PERIODS_MS, leica_folder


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


def test_info_on_an_arrival_stamped_leica_prints_its_stamp_jitter_and_why(
    flight: Log, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = leica_folder(flight, tmp_path / "e", list(ARRIVAL_PERIODS_MS) * 40, "Leica Nova MS50")
    assert main(["info", str(folder)]) == 0
    out = capsys.readouterr().out
    assert "leica0 position std 0.00173 m" in out
    line = next(ln for ln in out.splitlines() if "leica0 stamp jitter" in ln)
    assert "14.4 ms" in line and "stamped on arrival" in line and "T = 50.0 ms" in line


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


def _described_bag(flight: Log, path: Path) -> Path:
    """A bag whose IMU messages carry covariances (a sensor description) and whose first pose
    arrives before its stamp (a data warning)."""
    imu = flight.imu.copy()
    for c in ("var_wx", "var_wy", "var_wz"):
        imu[c] = 0.0034**2
    for c in ("var_ax", "var_ay", "var_az"):
        imu[c] = 0.04**2
    pose = flight.pose.copy()
    t_recv_ns = pose["t_recv_ns"].to_numpy().copy()
    t_recv_ns[0] = pose.index[0] - 1
    pose["t_recv_ns"] = t_recv_ns
    return save(Log(imu, pose, flight.truth, flight.meta), path, format="ros1")


def _info(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[str, str]:
    assert main(["info", *argv]) == 0
    captured = capsys.readouterr()
    return captured.out, captured.err


def test_a_warm_info_prints_what_the_cold_one_did_without_loading(
    flight: Log, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import estwork.cli.info as info_cli

    bag = _described_bag(flight, tmp_path / "f.bag")
    cold = _info(capsys, str(bag))
    assert "selected: imu /imu" in cold[0] and "REP 145" in cold[0]  # both parts after the inventory
    assert "arrive before their stamp" in cold[1]

    def fail(*_a: object, **_k: object) -> None:
        msg = "the log was loaded again"
        raise AssertionError(msg)

    monkeypatch.setattr(info_cli, "load_selected", fail)
    assert _info(capsys, str(bag)) == cold
    with pytest.raises(AssertionError, match="loaded again"):
        main(["info", str(bag), "--no-cache"])
    capsys.readouterr()
    monkeypatch.undo()
    assert _info(capsys, str(bag), "--no-cache") == cold  # decoded afresh: the same text


def test_info_summary_misses_the_cache_for_a_changed_log_or_other_options(
    flight: Log, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = save(flight, tmp_path / "f.bag", format="ros1")
    first, _ = _info(capsys, str(bag))
    shifted, _ = _info(capsys, str(bag), "--pose-time-offset", "0.25")
    assert "stamps shifted +0.25 s" in shifted and "shifted" not in first
    assert _info(capsys, str(bag))[0] == first
    shorter = Log(flight.imu.iloc[:100], flight.pose.iloc[:10], None, flight.meta)
    save(shorter, bag, format="ros1", overwrite=True)
    os.utime(bag, ns=(1, 1))
    changed, _ = _info(capsys, str(bag))
    assert "(100 samples" in changed and "truth - (0)" in changed
    assert changed == _info(capsys, str(bag), "--no-cache")[0]


def _tum(path: Path, rows: int) -> Path:
    path.write_text("".join(f"{1.7e9 + 0.01 * k:.2f} 0 0 1 0 0 0 1\n" for k in range(rows)))
    return path


def test_info_summary_follows_a_changed_truth_file(
    flight: Log, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = save(flight, tmp_path / "f.bag", format="ros1")
    truth = _tum(tmp_path / "gt.txt", 50)
    assert f"truth {truth} (50)" in _info(capsys, str(bag), "--truth", str(truth))[0]
    _tum(truth, 70)
    os.utime(truth, ns=(2, 2))
    assert f"truth {truth} (70)" in _info(capsys, str(bag), "--truth", str(truth))[0]


def _imported(argv: list[str]) -> tuple[str, set[str]]:
    """Stdout of ``python -X importtime -m estwork ARGV`` and the modules it imported."""
    env = dict(os.environ)
    root = str(Path(estwork.__file__).resolve().parents[1])
    env["PYTHONPATH"] = os.pathsep.join([root, env.get("PYTHONPATH", "")])
    proc = subprocess.run(
        [sys.executable, "-X", "importtime", "-m", "estwork", *argv],
        capture_output=True,
        text=True,
        check=True,
        env=env,
    )
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("import time:")]
    names = {ln.rsplit("|", 1)[-1].strip() for ln in lines}
    return proc.stdout, names


def test_a_warm_info_imports_neither_pandas_nor_the_decoders(flight: Log, tmp_path: Path) -> None:
    bag = _described_bag(flight, tmp_path / "f.bag")
    cold, cold_names = _imported(["info", str(bag)])
    assert {"pandas", "estwork.io.bag"} <= cold_names  # the first run decodes
    warm, warm_names = _imported(["info", str(bag)])
    assert warm == cold
    assert not {"pandas", "numpy", "pyarrow", "estwork.io.formats", "estwork.io.bag"} & warm_names
    again, again_names = _imported(["info", str(bag), "--no-cache"])
    assert again == cold and {"pandas", "estwork.io.bag"} <= again_names


def test_an_ambiguous_choice_is_cached_too_and_a_topic_option_resolves_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import estwork.cli.info as info_cli
    from estwork.io.log import with_pose_streams
    from estwork.sim.kinematic import SyntheticSpec, pose_stream_from_truth, synthetic_log
    from estwork.sim.params import PoseSensorParams

    gnss = PoseSensorParams(rate_hz=5.0, delay_s=0.25, position_std_m=0.05, topic="/gnss", position_only=True)
    log = synthetic_log(SyntheticSpec(duration_s=2.0), seed=5)
    assert log.truth is not None
    two = with_pose_streams(log, [pose_stream_from_truth(log.truth, gnss, seed=6)])
    bag = save(two, tmp_path / "two.bag", format="ros1")
    cold = _info(capsys, str(bag))
    assert "selected: nothing yet:" in cold[0] and "--pose-topic" in cold[0]
    real = info_cli.load_selected
    calls: list[str | None] = []

    def counted(args: argparse.Namespace) -> Log:
        calls.append(args.pose_topic)
        return real(args)

    monkeypatch.setattr(info_cli, "load_selected", counted)
    assert _info(capsys, str(bag)) == cold and calls == []
    chosen, _ = _info(capsys, str(bag), "--pose-topic", "/gnss")
    assert "pose /gnss (10 positions)" in chosen and calls == ["/gnss"]


def test_a_reader_that_stops_early_ends_info_quietly(
    flight: Log, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """``estwork info LOG | head -1``: the closed pipe is the reader's choice, not an error."""
    import io
    import os
    import sys

    fd = os.open(tmp_path / "sink", os.O_WRONLY | os.O_CREAT)

    class ClosedPipe(io.TextIOBase):
        def write(self, text: str) -> int:
            raise BrokenPipeError(32, "Broken pipe")

        def fileno(self) -> int:
            return fd

    bag = save(flight, tmp_path / "f.bag", format="ros1")
    monkeypatch.setattr(sys, "stdout", ClosedPipe())
    assert main(["info", str(bag)]) == 141
    assert "Traceback" not in capsys.readouterr().err
