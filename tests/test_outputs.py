"""Output paths: refused before the work, replaced only when estwork's own, atomically."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import pytest

from estwork.errors import OutputError
from estwork.outputs import MARKER, atomic_dir, atomic_file, check_output, is_complete, read_marker


def _tree_hash(root: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        h.update(str(p.relative_to(root)).encode())
        if p.is_file():
            h.update(p.read_bytes())
    return h.hexdigest()


def test_output_equal_to_or_inside_an_input_is_refused(tmp_path: Path) -> None:
    data = tmp_path / "euroc"
    (data / "mav0").mkdir(parents=True)
    with pytest.raises(OutputError, match="is the input"):
        check_output(data, inputs=[data], kind="run")
    with pytest.raises(OutputError, match="inside the input"):
        check_output(data / "runs" / "a", inputs=[data], kind="run")
    with pytest.raises(OutputError, match="contains the input"):
        check_output(tmp_path, inputs=[data], kind="run", force=True)


def test_output_under_a_file_or_unwritable_place_is_refused(tmp_path: Path) -> None:
    f = tmp_path / "file.txt"
    f.write_text("x")
    with pytest.raises(OutputError, match="not a folder"):
        check_output(f / "run", kind="run")
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if os.access(locked, os.W_OK):
            pytest.skip("running as a user who can write anywhere")
        with pytest.raises(OutputError, match="not writable"):
            check_output(locked / "run", kind="run")
    finally:
        locked.chmod(0o700)


def test_current_folder_is_never_an_output(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(OutputError, match="current folder"):
        check_output(Path("."), kind="run", force=True)


def test_existing_output_needs_force_and_must_be_estworks_own(tmp_path: Path) -> None:
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("years of work")
    before = _tree_hash(foreign)
    for force in (False, True):  # never "pass --force" for what --force would refuse
        with pytest.raises(OutputError, match="did not write") as refused:
            check_output(foreign, kind="run", force=force)
        assert "--force" not in str(refused.value)
    assert _tree_hash(foreign) == before
    own = tmp_path / "own"
    with atomic_dir(own, "run") as tmp:
        (tmp / "metrics.json").write_text("{}")
    with pytest.raises(OutputError, match="exists; pass --force"):
        check_output(own, kind="run")
    check_output(own, kind="run", force=True)  # accepted
    with pytest.raises(OutputError, match="estwork run, not a report"):
        check_output(own, kind="report", force=True)


def test_existing_file_is_replaced_only_when_recognised(tmp_path: Path) -> None:
    f = tmp_path / "out.bag"
    f.write_bytes(b"not a bag")
    with pytest.raises(OutputError, match="did not write"):
        check_output(f, kind="log", force=True, recognise=lambda p: p.read_bytes().startswith(b"#ROSBAG"))
    f.write_bytes(b"#ROSBAG V2.0\n")
    check_output(f, kind="log", force=True, recognise=lambda p: p.read_bytes().startswith(b"#ROSBAG"))


def test_atomic_dir_marks_complete_and_replaces_in_one_step(tmp_path: Path) -> None:
    out = tmp_path / "run"
    with atomic_dir(out, "run", marker={"command": "estwork replay x"}) as tmp:
        (tmp / "a.txt").write_text("old")
        assert not out.exists()
    assert is_complete(out, "run")
    assert read_marker(out) is not None
    assert read_marker(out)["command"] == "estwork replay x"  # type: ignore[index]
    with atomic_dir(out, "run") as tmp:
        (tmp / "b.txt").write_text("new")
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "b.txt"]  # nothing of the old run is left
    assert [p.name for p in tmp_path.iterdir()] == ["run"]  # no temporary siblings remain


def test_interrupted_atomic_dir_keeps_the_old_output(tmp_path: Path) -> None:
    out = tmp_path / "run"
    with atomic_dir(out, "run") as tmp:
        (tmp / "a.txt").write_text("old")
    before = _tree_hash(out)

    def interrupted() -> None:
        with atomic_dir(out, "run") as tmp:
            (tmp / "a.txt").write_text("half")
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        interrupted()
    assert _tree_hash(out) == before
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_folder_without_marker_is_not_complete(tmp_path: Path) -> None:
    (tmp_path / "x").mkdir()
    assert not is_complete(tmp_path / "x")
    (tmp_path / "x" / MARKER).write_text("{broken")
    assert not is_complete(tmp_path / "x")


def test_interrupted_atomic_file_keeps_the_old_file(tmp_path: Path) -> None:
    f = tmp_path / "m.json"
    f.write_text("old")

    def failing() -> None:
        with atomic_file(f) as tmp:
            tmp.write_text("new")
            raise RuntimeError

    with pytest.raises(RuntimeError):
        failing()
    assert f.read_text() == "old"
    with atomic_file(f) as tmp:
        tmp.write_text("new")
    assert f.read_text() == "new"
    assert [p.name for p in tmp_path.iterdir()] == ["m.json"]


def test_an_output_that_appears_while_the_work_runs_is_left_alone(tmp_path: Path) -> None:
    """Checked absent at the start, somebody else's by the end: not replaced; the result set aside."""
    out = tmp_path / "run"
    check_output(out, kind="run")
    out.mkdir()  # another program (or another estwork) takes the path meanwhile
    (out / "thesis.txt").write_text("precious")
    appeared = r"appeared while this command ran.*finished result is in"
    with pytest.raises(OutputError, match=appeared) as err, atomic_dir(out, "run") as tmp:
        (tmp / "metrics.json").write_text("{}")
    assert (out / "thesis.txt").read_text() == "precious" and sorted(p.name for p in out.iterdir()) == [
        "thesis.txt"
    ]
    kept = tmp_path / f"run.estwork-{os.getpid()}"
    assert str(kept) in str(err.value) and is_complete(kept, "run") and (kept / "metrics.json").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run", kept.name]  # no temporary left
    # a file output the same way; the set-aside name keeps the suffix
    bag = tmp_path / "flight.bag"
    check_output(bag, kind="log", recognise=lambda p: False)
    bag.write_text("recorded")
    with pytest.raises(OutputError, match="appeared"), atomic_file(bag) as tmp:
        tmp.write_text("new")
    assert (
        bag.read_text() == "recorded"
        and (tmp_path / f"flight.estwork-{os.getpid()}.bag").read_text() == "new"
    )


def test_a_replaced_output_must_still_be_estworks_own_when_the_work_ends(tmp_path: Path) -> None:
    out = tmp_path / "run"
    with atomic_dir(out, "run") as tmp:
        (tmp / "a").write_text("old")
    check_output(out, kind="run", force=True)
    import shutil

    shutil.rmtree(out)
    out.mkdir()  # no marker now: not estwork's
    with pytest.raises(OutputError, match="did not write"), atomic_dir(out, "run") as tmp:
        (tmp / "a").write_text("new")
    assert list(out.iterdir()) == []
    # what this command wrote itself it may write again (a run folder kept after a divergence, then the run)
    fresh = tmp_path / "fresh"
    check_output(fresh, kind="run")
    for text in ("first", "second"):
        with atomic_dir(fresh, "run") as tmp:
            (tmp / "a").write_text(text)
    assert (fresh / "a").read_text() == "second"


@pytest.mark.parametrize("mask", [0o022, 0o002])
def test_outputs_get_the_usual_permissions(tmp_path: Path, mask: int) -> None:
    """An output has the mode the umask gives (mkdtemp and mkstemp would make it private)."""
    from estwork.io import save
    from estwork.sim.kinematic import SyntheticSpec, synthetic_log

    log = synthetic_log(SyntheticSpec(duration_s=0.5), seed=1)
    old = os.umask(mask)
    try:
        with atomic_dir(tmp_path / "run", "run") as tmp:
            (tmp / "a").write_text("x")
        with atomic_file(tmp_path / "f.txt") as tmp:
            tmp.write_text("x")
        for fmt in ("euroc", "parquet", "ros1"):
            save(log, tmp_path / f"log-{fmt}", format=fmt)
    finally:
        os.umask(old)
    folder, file = 0o777 & ~mask, 0o666 & ~mask
    assert (tmp_path / "run").stat().st_mode & 0o777 == folder
    assert (tmp_path / "f.txt").stat().st_mode & 0o777 == file
    assert (tmp_path / "log-euroc").stat().st_mode & 0o777 == folder
    assert (tmp_path / "log-parquet").stat().st_mode & 0o777 == folder
    assert (tmp_path / "log-ros1").stat().st_mode & 0o777 == file


def test_a_command_leaves_no_claim_behind_for_the_next_in_the_same_process(tmp_path: Path) -> None:
    """What one command checked does not hold for a later save() of the same path in the process."""
    import shutil

    from estwork.cli import main
    from estwork.io import save
    from estwork.sim.kinematic import SyntheticSpec, synthetic_log

    log = synthetic_log(SyntheticSpec(duration_s=1.0), seed=2)
    bag = save(log, tmp_path / "in.bag", format="ros1")
    out = tmp_path / "r"
    assert main(["replay", str(bag), "--filter", "ekf", "--oosm", "naive", "-o", str(out), "--quiet"]) == 0
    shutil.rmtree(out)
    save(log, out, format="parquet")
    save(log, out, format="parquet", overwrite=True)  # its own log, replaced as asked
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.bag", "r"]
    never = tmp_path / "never"
    check_output(never, kind="log")  # checked absent by a command that ended before writing it ...
    assert main(["info", str(bag)]) == 0  # ... and any command's end forgets it
    never.mkdir()  # created since, and replaced through the API, which asks for no check
    save(log, never, format="parquet", overwrite=True)
    assert (never / "imu.parquet").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.bag", "never", "r"]
