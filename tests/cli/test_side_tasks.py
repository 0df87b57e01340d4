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


_RUNNER_SCRIPT = """
import sys, time
from pathlib import Path
from estwork.cli.side_tasks import SideRunner

runner = SideRunner([("long", sys.argv[2:])], Path(sys.argv[1]), lanes=1)
while not runner._procs:
    time.sleep(0.01)
print(runner._procs[0].pid, flush=True)
runner.wait()
"""


def test_a_command_ends_when_the_process_that_started_it_is_killed_outright(tmp_path: Path) -> None:
    """``kill -9`` of the starter (a demo) leaves no child running on for nobody, nor its partial output."""
    import subprocess
    import sys

    long = ["sample", "long.bag", "--duration", "3000", "--quiet"]  # seconds of writing a large bag
    starter = subprocess.Popen(
        [sys.executable, "-c", _RUNNER_SCRIPT, str(tmp_path), *long], stdout=subprocess.PIPE, text=True
    )
    assert starter.stdout is not None
    child = int(starter.stdout.readline())
    deadline = time.monotonic() + 120
    while not any(".tmp-" in p.name for p in tmp_path.iterdir()):  # its temporary output is being written
        assert _state(child) not in ("", "Z"), "the command ended before its temporary output appeared"
        assert time.monotonic() < deadline, "no temporary output within 120 s"
        time.sleep(0.02)
    starter.kill()
    starter.wait()
    deadline = time.monotonic() + 15
    while _state(child) not in ("", "Z"):
        assert time.monotonic() < deadline, "the command ran on after the process that started it was killed"
        time.sleep(0.05)
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # the temporary removed, no bag finished


def _state(pid: int) -> str:
    """The state letter of process ``pid`` (``Z``: ended, not yet reaped), "" when it has gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("State:"):
                return line.split()[1]
    except OSError:
        return ""
    return ""


def test_a_command_whose_starter_has_already_gone_does_not_start() -> None:
    """The pid in ``ESTWORK_END_WITH_PARENT`` is not its parent's: it ends at once, 143, one line."""
    import os
    import subprocess
    import sys

    from estwork.lifetime import PARENT_ENV

    gone = subprocess.run(
        [sys.executable, "-m", "estwork", "--help"],
        env={**os.environ, PARENT_ENV: "1"},  # pid 1 did not start it
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert (gone.returncode, gone.stdout, gone.stderr) == (143, "", "estwork: terminated\n")
    here = subprocess.run(
        [sys.executable, "-m", "estwork", "--help"],
        env={**os.environ, PARENT_ENV: str(os.getpid())},
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert here.returncode == 0 and "usage: estwork" in here.stdout


def test_the_parent_pid_is_not_passed_on_to_the_commands_own_children() -> None:
    """Its children (a compare's workers, a tune's) have it for their parent, not the pid given to it."""
    import os
    import subprocess
    import sys

    from estwork.lifetime import PARENT_ENV, end_with_parent_from_environment

    script = (
        "import os, sys\n"
        "from estwork.lifetime import end_with_parent_from_environment\n"
        "print(end_with_parent_from_environment(), os.environ.get(sys.argv[1], 'unset'))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", script, PARENT_ENV],
        env={**os.environ, PARENT_ENV: str(os.getpid())},
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    assert done.stdout.split() == ["True", "unset"]
    assert PARENT_ENV not in os.environ and end_with_parent_from_environment()  # nothing to do without it
