"""``SideRunner``: estwork commands as child processes, their outcomes kept, stopped on demand."""

from __future__ import annotations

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


def test_stop_ends_a_running_command_and_starts_no_more(tmp_path: Path) -> None:
    long = ["simulate", "figure8", "--duration", "3600", "-o", "long.bag", "--quiet"]
    runner = SideRunner([("long", long), ("next", ["--help"])], tmp_path, lanes=1)
    time.sleep(1.0)
    t0 = time.monotonic()
    runner.stop(grace_s=10.0)
    assert time.monotonic() - t0 < 10.0
    results = runner.wait()
    assert results["long"] == (143, "estwork: terminated")  # ended by SIGTERM, through estwork's handler
    assert "next" not in results  # and the next one never started
