"""``SideRunner``: estwork commands as child processes, their outcomes kept, stopped on demand."""

from __future__ import annotations

import signal
import time
from pathlib import Path

from estwork.cli.side_tasks import SideRunner


def test_each_command_runs_in_the_folder_and_keeps_its_exit_code_and_last_error_line(tmp_path: Path) -> None:
    runner = SideRunner(
        [("help", ["--help"]), ("missing", ["info", "nowhere.bag"]), ("again", ["--help"])], tmp_path, lanes=2
    )
    ticks: list[int] = []
    results = runner.wait(ticks.append)
    assert results["help"] == (0, "") and results["again"] == (0, "")
    code, line = results["missing"]
    assert code == 1 and line.startswith("estwork: error:") and "nowhere.bag" in line
    assert sum(ticks) == 3


def _catches_sigterm(pid: int) -> bool:
    """Whether process ``pid`` has a SIGTERM handler installed (``SigCgt`` in ``/proc/PID/status``)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("SigCgt:"):
            return bool(int(line.split()[1], 16) >> (signal.SIGTERM - 1) & 1)
    return False


def _wait_until_estwork_handles_sigterm(runner: SideRunner) -> None:
    """Until the first command is past its start-up: a SIGTERM before that kills Python outright (-15)."""
    deadline = time.monotonic() + 120
    while not (runner._procs and Path(f"/proc/{runner._procs[0].pid}").is_dir()):
        assert time.monotonic() < deadline, "the command never started"
        time.sleep(0.05)
    while not _catches_sigterm(runner._procs[0].pid):
        assert runner._procs[0].poll() is None, "the command ended before it installed its handler"
        assert time.monotonic() < deadline, "no SIGTERM handler within 120 s"
        time.sleep(0.05)


def test_stop_ends_a_running_command_and_starts_no_more(tmp_path: Path) -> None:
    long = ["simulate", "figure8", "--duration", "3600", "-o", "long.bag", "--quiet"]
    runner = SideRunner([("long", long), ("next", ["--help"])], tmp_path, lanes=1)
    _wait_until_estwork_handles_sigterm(runner)
    t0 = time.monotonic()
    runner.stop(grace_s=10.0)
    assert time.monotonic() - t0 < 10.0
    results = runner.wait()
    assert results["long"] == (143, "estwork: terminated")  # ended by SIGTERM, through estwork's handler
    assert "next" not in results  # and the next one never started
