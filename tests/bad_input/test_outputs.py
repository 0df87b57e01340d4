"""Outputs of sample and simulate: checked before the work, --force only on estwork's own, atomic."""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from estwork.io import save
from estwork.io.save import LOG_MARKER
from estwork.outputs import MARKER
from estwork.sim.kinematic import SyntheticSpec, synthetic_log
from tests.bad_input.conftest import assert_one_error
from tests.conftest import sha256_tree


def test_the_log_marker_is_the_output_marker() -> None:
    assert LOG_MARKER == MARKER


def test_sample_refuses_an_existing_output_without_force(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "s.bag"
    assert cli("sample", str(out), "--duration", "1").code == 0
    before = out.read_bytes()
    result = cli("sample", str(out), "--duration", "1")
    assert_one_error(result, 1, "exists", "--force")
    assert out.read_bytes() == before


def test_a_file_estwork_did_not_write_is_refused_without_advising_force(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "s.bag"
    out.write_bytes(b"precious")
    result = cli("sample", str(out), "--duration", "1")
    assert_one_error(result, 1, "exists", "did not write", "remove it yourself")
    assert "--force" not in result.err
    assert out.read_bytes() == b"precious"
    assert out.read_bytes() == b"precious"


def test_sample_force_refuses_a_file_estwork_did_not_write(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "s.bag"
    out.write_bytes(b"precious")
    result = cli("sample", str(out), "--duration", "1", "--force")
    assert_one_error(result, 1, "did not write")
    assert out.read_bytes() == b"precious"


def test_sample_force_refuses_a_foreign_folder(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "folder"
    out.mkdir()
    (out / "thesis.tex").write_text("years of work")
    result = cli("sample", str(out), "--duration", "1", "--force")
    assert_one_error(result, 1, "did not write")
    assert (out / "thesis.tex").read_text() == "years of work"


def test_sample_force_refuses_the_current_folder(
    cli, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.chdir(tmp_path)
    (tmp_path / "keep.txt").write_text("x")
    result = cli("sample", ".", "--duration", "1", "--force")
    assert_one_error(result, 1, "current folder")
    assert (tmp_path / "keep.txt").exists()


def test_sample_under_a_file_is_refused_before_the_work(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    (tmp_path / "plain").write_text("x")
    result = cli("sample", str(tmp_path / "plain" / "s.bag"), "--duration", "1")
    assert_one_error(result, 1, "not a folder")


@pytest.mark.parametrize("command", ["sample", "simulate t3_1_hover -o"])
def test_an_output_suffix_that_names_no_format_is_refused(cli, tmp_path: Path, command: str) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "flight.txt"  # without the check: a ROS 2 bag folder named flight.txt
    result = cli(*command.split(), str(out), "--duration", "1")
    assert_one_error(result, 1, "flight.txt", "flight.bag, flight.mcap or flight/", "--format")
    assert not out.exists()
    assert cli(*command.split(), str(out), "--duration", "1", "--format", "ros2", "--quiet").code == 0
    assert (out / "metadata.yaml").is_file()  # asked for by name: a ROS 2 bag folder


def _recorded_bag(path: Path) -> Path:
    """A ROS 1 bag as ``rosbag record`` would leave it: an IMU topic, callerid a real node's."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    imu_type = store.types["sensor_msgs/msg/Imu"]
    header = store.types["std_msgs/msg/Header"]
    vec, quat = store.types["geometry_msgs/msg/Vector3"], store.types["geometry_msgs/msg/Quaternion"]
    stamp = store.types["builtin_interfaces/msg/Time"]
    with Writer(path) as writer:
        conn = writer.add_connection("/imu", "sensor_msgs/msg/Imu", typestore=store, callerid="/imu_node")
        for k in range(3):
            msg = imu_type(
                header(seq=k, stamp=stamp(sec=1, nanosec=5_000_000 * k), frame_id="imu"),
                quat(0.0, 0.0, 0.0, 1.0),
                np.zeros(9),
                vec(0.0, 0.0, 0.0),
                np.zeros(9),
                vec(0.0, 0.0, 9.81),
                np.zeros(9),
            )
            writer.write(conn, 1_000_000_000 + 5_000_000 * k, store.serialize_ros1(msg, conn.msgtype))
    return path


@pytest.mark.parametrize("command", ["sample", "simulate t3_1_hover -o"])
def test_force_refuses_a_recorded_bag_of_a_format_estwork_writes(cli, tmp_path: Path, command: str) -> None:  # type: ignore[no-untyped-def]
    bag = _recorded_bag(tmp_path / "flight.bag")
    assert cli("info", str(bag)).code == 0  # a bag estwork reads, in the format it writes
    before = sha256_tree(bag)
    result = cli(*command.split(), str(bag), "--duration", "1", "--force")
    assert_one_error(result, 1, "flight.bag", "did not write")
    assert sha256_tree(bag) == before


def test_an_odometry_bag_is_replaced_with_force_only_when_estwork_wrote_it(
    cli, tiny_bag: Path, tmp_path: Path
) -> None:  # type: ignore[no-untyped-def]
    base = ["replay", str(tiny_bag), "--filter", "ekf", "--oosm", "naive", "--quiet"]
    for name in ("odom", "odom.bag", "odom.mcap"):
        odom = tmp_path / name
        assert cli(*base, "-o", str(tmp_path / "r"), "--odometry-bag", str(odom), "--force").code == 0
        first = sha256_tree(odom)
        again = cli(*base, "-o", str(tmp_path / "r"), "--odometry-bag", str(odom))
        assert_one_error(again, 1, "exists", "--force")
        assert cli(*base, "-o", str(tmp_path / "r"), "--odometry-bag", str(odom), "--force").code == 0
        assert odom.exists() and (odom.is_dir() or sha256_tree(odom) == first)
    recorded = _recorded_bag(tmp_path / "recorded.bag")
    before = sha256_tree(recorded)
    refused = cli(*base, "-o", str(tmp_path / "r"), "--odometry-bag", str(recorded), "--force")
    assert_one_error(refused, 1, "recorded.bag", "did not write")
    assert sha256_tree(recorded) == before
    inside = cli(*base, "-o", str(tmp_path / "r2"), "--odometry-bag", str(tmp_path / "r2"))
    assert_one_error(inside, 1, "--odometry-bag", "overlaps the run folder")
    assert not (tmp_path / "r2").exists()


def test_simulate_may_not_overwrite_its_scenario(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    scenario = tmp_path / "sc.toml"
    scenario.write_text('name = "x"\n')
    before = sha256_tree(scenario)
    result = cli("simulate", str(scenario), "-o", str(scenario), "--force")
    assert_one_error(result, 1, "is the input")
    assert sha256_tree(scenario) == before


@pytest.mark.parametrize(("name", "fmt"), [("s.bag", "ros1"), ("s_ros2", "ros2")])
def test_sample_force_replaces_its_own_output(cli, tmp_path: Path, name: str, fmt: str) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / name
    assert cli("sample", str(out), "--duration", "1").code == 0
    first = sha256_tree(out)
    assert cli("sample", str(out), "--duration", "1", "--seed", "5", "--force").code == 0
    assert sha256_tree(out) != first
    leftovers = [p.name for p in tmp_path.iterdir() if p.name != name]
    assert leftovers == []


def test_save_overwrite_keeps_the_old_output_when_the_write_fails(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from estwork.io import formats

    log = synthetic_log(SyntheticSpec(duration_s=1.0), seed=0)
    out = save(log, tmp_path / "s.bag", format="ros1")
    before = sha256_tree(out)

    def broken(*args: object) -> None:
        raise KeyboardInterrupt

    fmt = formats.FORMATS["ros1"]
    monkeypatch.setitem(formats.FORMATS, "ros1", dataclasses.replace(fmt, write=broken))
    with pytest.raises(KeyboardInterrupt):
        save(log, out, format="ros1", overwrite=True)
    assert sha256_tree(out) == before
    assert sorted(os.listdir(tmp_path)) == ["s.bag"]


def _long_sample_writing(out: Path) -> subprocess.Popen[str]:
    """``estwork sample`` of a 3000 s flight into ``out``, returned once its temporary output exists."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "estwork", "sample", str(out), "--duration", "3000", "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    while not any(".tmp-" in p.name for p in out.parent.iterdir()):
        assert proc.poll() is None, "the sample ended before its temporary output appeared"
        assert time.monotonic() < deadline, "no temporary output within 120 s"
        time.sleep(0.05)
    return proc


def test_sigterm_while_writing_removes_the_partial_output(tmp_path: Path) -> None:
    """``kill`` during a write stops like Ctrl-C: exit 143, one line, no half-written bag or temporary."""
    proc = _long_sample_writing(tmp_path / "long.bag")
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143
    assert err.strip() == "estwork: terminated"
    assert list(tmp_path.iterdir()) == []


_STOP_IN_A_FINALIZER = """
import os, signal, sys, time
from estwork.cli import stops

stops.arm()
sys.unraisablehook = stops.stop_again
sent = getattr(signal, sys.argv[1])


class Finalized:
    def __del__(self):  # the signal's handler runs here, where its exception is dropped
        os.kill(os.getpid(), sent)
        time.sleep(0.2)


obj = Finalized()
try:
    del obj
    print("finalized", flush=True)
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        pass
    print("never stopped")
except KeyboardInterrupt as stop:
    print(type(stop).__name__)
"""


@pytest.mark.parametrize(("sent", "raised"), [("SIGTERM", "Terminated"), ("SIGINT", "KeyboardInterrupt")])
def test_a_stop_dropped_inside_a_finalizer_stops_the_command(sent: str, raised: str) -> None:
    """SIGTERM or SIGINT whose exception landed in a ``__del__`` (and was dropped) still stops it."""
    done = subprocess.run(
        [sys.executable, "-c", _STOP_IN_A_FINALIZER, sent],
        check=False,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.stdout.split() == ["finalized", raised]
    assert "Exception ignored in sys.unraisablehook" not in done.stderr


_SLOW_PARSE = """
import sys, time
from estwork import cli

real = cli.build_parser


def slow(commands):  # stands in for the command modules' imports, which take a second or more
    print("parsing", flush=True)
    time.sleep(30)
    return real(commands)


cli.build_parser = slow
sys.argv = ["estwork", "info", "nowhere.bag"]
sys.exit(cli.main())
"""


@pytest.mark.parametrize(
    ("sent", "code", "line"), [("SIGTERM", 143, "terminated"), ("SIGINT", 130, "interrupted")]
)
def test_a_stop_while_the_command_line_is_parsed_is_one_line(sent: str, code: int, line: str) -> None:
    """Parsing imports the command's modules: a stop then is the same clean stop, not a traceback or -15."""
    proc = subprocess.Popen(
        [sys.executable, "-c", _SLOW_PARSE], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    assert proc.stdout is not None and proc.stdout.readline() == "parsing\n"
    proc.send_signal(getattr(signal, sent))
    _, err = proc.communicate(timeout=60)
    assert (proc.returncode, err) == (code, f"estwork: {line}\n")


_FAKE_COMMAND = """
import atexit, os, signal, sys, time
from estwork import cli
import estwork.cli.info as info

mode, pause_s = sys.argv[1], float(sys.argv[2]) if len(sys.argv) > 2 else 0.0


class StoppedInside:  # its finalizer is where the stop lands, and is dropped
    def __del__(self):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.01)


class Failing:  # an error in a finalizer, printed by Python's hook: the stop lands in the printing
    def __del__(self):
        raise ValueError("from a finalizer")


def print_slowly(unraisable):
    os.kill(os.getpid(), signal.SIGTERM)
    time.sleep(0.01)


def run(args):
    if mode == "fail":
        print("running", flush=True)
        return 1
    if mode == "ignored":
        print("running", flush=True)
        time.sleep(pause_s)
        return 0
    if mode == "dropped-at-the-end":
        print("running", flush=True)
        obj = StoppedInside()
        del obj
        return 0
    if mode == "stopped-while-printing":
        print("running", flush=True)
        sys.__unraisablehook__ = print_slowly
        obj = Failing()
        del obj
        time.sleep(pause_s)
        return 0
    if mode == "swallowed":  # as numpy's C import does: the stop lands in it and comes out as its error
        print("running", flush=True)
        try:
            time.sleep(60)
        except BaseException:
            raise ImportError('PyCapsule_Import could not import module "datetime"') from None
    try:
        print("running", flush=True)  # inside the try: a stop from now on is cleaned up
        time.sleep(60)
    except BaseException:  # the command's clean-up of a stop: a temporary output removed, say
        print("cleaning", flush=True)
        time.sleep(pause_s)
        print("cleaned", flush=True)
        raise
    return 0


def shutdown():  # stands in for the interpreter's shutdown: threads joined, pools closed
    print("exiting", flush=True)
    time.sleep(30)


info.run = run
atexit.register(shutdown)
sys.argv = ["estwork", "info", "nowhere.bag"]
sys.exit(cli.main())
"""


def _fake_command(*args: str) -> subprocess.Popen[str]:
    """An estwork process whose command (``run``) and shutdown are the stand-ins of :data:`_FAKE_COMMAND`."""
    proc = subprocess.Popen(
        [sys.executable, "-c", _FAKE_COMMAND, *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None and proc.stdout.readline() == "running\n"
    return proc


@pytest.mark.parametrize("second", ["SIGTERM", "SIGINT"])
def test_a_second_stop_is_held_until_the_clean_up_of_the_first_is_done(second: str) -> None:
    """A stop, then another: the clean-up finishes, the exit is the first stop's, the shutdown skipped."""
    proc = _fake_command("stop", "1.0")
    proc.send_signal(signal.SIGTERM)
    assert proc.stdout is not None and proc.stdout.readline() == "cleaning\n"
    proc.send_signal(getattr(signal, second))
    out, err = proc.communicate(timeout=20)  # not the 30 s of the shutdown
    assert (proc.returncode, out, err) == (143, "cleaned\n", "estwork: terminated\n")


def test_a_third_stop_ends_a_clean_up_that_does_not_finish() -> None:
    proc = _fake_command("stop", "30")
    proc.send_signal(signal.SIGINT)
    assert proc.stdout is not None and proc.stdout.readline() == "cleaning\n"
    proc.send_signal(signal.SIGINT)
    time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=20)
    assert (proc.returncode, out, err) == (130, "", "")


def test_a_stop_during_the_shutdown_of_a_finished_command_keeps_its_exit_code() -> None:
    proc = _fake_command("fail")
    assert proc.stdout is not None and proc.stdout.readline() == "exiting\n"
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=20)
    assert (proc.returncode, out, err) == (1, "", "")


def test_a_stop_dropped_in_a_finalizer_just_before_the_end_still_stops_the_command() -> None:
    """The command ends before the stop comes back: it still reports the stop, not success."""
    proc = _fake_command("dropped-at-the-end")
    out, err = proc.communicate(timeout=20)
    assert (proc.returncode, out, err) == (143, "", "estwork: terminated\n")


def test_a_stop_that_lands_while_python_prints_another_finalizer_error_stops_the_command() -> None:
    proc = _fake_command("stopped-while-printing", "30")
    out, err = proc.communicate(timeout=20)  # not the 30 s the command would take
    assert (proc.returncode, out, err) == (143, "", "estwork: terminated\n")


def test_a_signal_the_process_was_started_with_ignored_stays_ignored() -> None:
    """The background job of a shell script ignores Ctrl-C, as any Python program does."""
    ignoring = (  # what a shell does for a background job: SIGINT ignored, then the program started
        "import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_IGN); "
        "os.execv(sys.executable, [sys.executable, '-c', *sys.argv[1:]])"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", ignoring, _FAKE_COMMAND, "ignored", "1.0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None and proc.stdout.readline() == "running\n"
    proc.send_signal(signal.SIGINT)
    assert proc.stdout.readline() == "exiting\n"  # it went on to its end
    proc.send_signal(signal.SIGTERM)  # what it does not ignore still stops it (here during the shutdown)
    _, err = proc.communicate(timeout=20)
    assert (proc.returncode, err) == (0, "")


def test_an_error_in_a_finalizer_is_still_printed() -> None:
    """The CLI's unraisable hook hands every exception that is not a stop to Python's own."""
    script = (
        "import sys\nfrom estwork.cli import stops\nsys.unraisablehook = stops.stop_again\n"
        "class F:\n    def __del__(self):\n        raise ValueError('from a finalizer')\n"
        "f = F()\ndel f\nprint('went on')\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", script], check=False, capture_output=True, text=True, timeout=60
    )
    assert done.stdout == "went on\n"
    assert "Exception ignored in" in done.stderr and "ValueError: from a finalizer" in done.stderr


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_temporaries_of_a_dead_writer_on_this_machine_are_swept_and_no_others(tmp_path: Path) -> None:
    from estwork.outputs import _owner, atomic_dir, scratch_file

    out = tmp_path / "run"
    dead, me = _dead_pid(), os.getpid()
    stale = tmp_path / f".run.tmp-{_owner()}-{dead}-abc"
    stale.mkdir()
    (stale / "x.parquet").write_bytes(b"x" * 100)
    stale_file = tmp_path / f".run.tmp-{_owner()}-{dead}-def"
    stale_file.write_bytes(b"y")
    keep = [
        tmp_path / f".run.tmp-{_owner()}-{me}-ghi",  # a live writer (this process)
        tmp_path / f".run.tmp-0badc0de-{dead}-jkl",  # another machine's: its pid says nothing here
        tmp_path / f".run.side-{_owner()}-{dead}-mno",  # another kind of temporary
        tmp_path / f".runs.tmp-{_owner()}-{dead}-pqr",  # another output's
        tmp_path / f".run.old-{_owner()}-{dead}-stu",  # a replaced output on its way out: never swept
    ]
    for path in keep:
        path.mkdir()
    with atomic_dir(out, "run") as tmp:
        assert tmp.name.startswith(f".run.tmp-{_owner()}-{me}-")
        (tmp / "a.txt").write_text("a")
    assert not stale.exists() and not stale_file.exists()
    assert all(path.is_dir() for path in keep)
    assert (out / "a.txt").read_text() == "a"
    other = scratch_file(tmp_path / "f.csv")
    assert other.is_file() and other.name.startswith(f".f.csv.tmp-{_owner()}-{me}-")


def test_a_sample_killed_outright_leaves_a_temporary_that_the_next_write_removes(tmp_path: Path) -> None:
    """SIGKILL cannot be caught: the half-written bag stays hidden until estwork writes that output again."""
    out = tmp_path / "long.bag"
    proc = _long_sample_writing(out)
    proc.kill()
    proc.communicate(timeout=60)
    left = [p.name for p in tmp_path.iterdir()]
    assert len(left) == 1 and left[0].startswith(".long.bag.tmp-")
    code = subprocess.run(
        [sys.executable, "-m", "estwork", "sample", str(out), "--duration", "2", "--quiet"],
        check=False,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert code.returncode == 0, code.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["long.bag"]


def test_a_stop_with_stderr_closed_by_its_reader_still_exits_143() -> None:
    """Its stderr a pipe whose reader went away: the line cannot be written, the exit code still says why."""
    proc = _fake_command("stop", "0")
    assert proc.stderr is not None
    proc.stderr.close()
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=20)
    assert proc.returncode == 143


def test_an_output_someone_else_creates_while_estwork_writes_it_is_left_alone(tmp_path: Path) -> None:
    """Checked absent at the start, another program's file by the end: exit 1, one line, the file kept,
    estwork's finished log set aside under a name the line gives."""
    out = tmp_path / "long.bag"
    proc = _long_sample_writing(out)
    out.write_text("recorded by somebody else")
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 1, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    kept = tmp_path / f"long.estwork-{proc.pid}.bag"
    assert len(lines) == 1 and lines[0].startswith("estwork: error:") and "appeared" in lines[0], lines
    assert str(kept) in lines[0]
    assert out.read_text() == "recorded by somebody else"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([out.name, kept.name])
    assert kept.stat().st_size > 1_000_000  # the finished 3000 s log


def test_a_stop_that_a_library_turns_into_its_own_error_is_still_the_stop() -> None:
    """A SIGTERM during numpy's import came out as numpy's ImportError, a traceback and exit 1."""
    proc = _fake_command("swallowed")  # running
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert (proc.returncode, err) == (143, "estwork: terminated\n")
