"""run_compare: atomic job folders, failing jobs recorded and retried, resume redoes nothing,
the results do not depend on --jobs or the executor."""

from __future__ import annotations

import contextlib
import importlib.machinery
import json
import os
import re
import signal
import subprocess
import sys
import time
import types
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

import estwork.replay
from estwork.compare import TIMING_COLUMNS, CompareResult, run_compare
from estwork.errors import DataError, OutputError
from estwork.eval.metrics import truth_at_estimates
from estwork.io import load
from estwork.outputs import MARKER, is_complete, read_marker
from estwork.replay.rundir import read_run
from tests.compare.conftest import small_spec
from tests.conftest import completed_on


def comparable(table: pd.DataFrame) -> pd.DataFrame:
    """The results without the columns that time the machine."""
    return table.drop(columns=[c for c in TIMING_COLUMNS if c in table.columns])


@pytest.fixture(scope="module")
def reference(short_bag: Path, tmp_path_factory: pytest.TempPathFactory) -> CompareResult:
    """The uninterrupted compare, run in this process."""
    return run_compare(small_spec(short_bag), tmp_path_factory.mktemp("ref") / "cmp")


def test_a_compare_writes_one_complete_run_folder_per_job_and_the_table(
    reference: CompareResult, short_bag: Path
) -> None:
    out = reference.out
    truth = load(short_bag).truth
    assert truth is not None
    assert len(reference.job_ids) == 4 and reference.ran == reference.job_ids and not reference.failed
    assert is_complete(out, "compare")
    for job_id in reference.job_ids:
        job_dir = out / "jobs" / job_id
        assert is_complete(job_dir, "run")
        marker = read_marker(job_dir)
        assert marker is not None and marker["job_id"] == job_id and marker["filter"] == "ekf"
        for name in ("config.toml", "estimates.parquet", "innovations.parquet", "metrics.json"):
            assert (job_dir / name).is_file(), name
        run = read_run(job_dir)  # the truth at the online stamps, as replay writes it: the report draws it
        assert run.truth_at is not None
        pd.testing.assert_frame_equal(run.truth_at, truth_at_estimates(truth, run.states.index))
    assert not [p for p in (out / "jobs").iterdir() if p.name.startswith(".")]  # no temporaries left
    table = pd.read_parquet(out / "results.parquet")
    csv = pd.read_csv(out / "results.csv")
    assert list(table["job_id"]) == sorted(reference.job_ids) == list(csv["job_id"])
    assert (table["status"] == "ok").all()
    params = ("log", "filter", "oosm", "config", "measurement.position_std_m")
    for col in (*params, "position_rmse_m", "nis_mean"):
        assert col in table.columns, col
    pd.testing.assert_frame_equal(comparable(table), comparable(reference.results))
    assert table["position_rmse_m"].between(0.0, 0.1).all()
    reprocess = table[table["oosm"] == "reprocess"]
    assert reprocess["position_rmse_filtered_m"].notna().all()


def _failing_replay(monkeypatch: pytest.MonkeyPatch, calls: list[str]) -> None:
    """``replay`` raises for reprocess with 0.02 m pose noise; every call is counted."""
    real = estwork.replay.replay

    def flaky(log: Any, filt: Any, strategy: str, tuning: Any, **kw: Any) -> Any:
        calls.append(strategy)
        if strategy == "reprocess" and tuning.measurement.position_std_m == 0.02:
            msg = "injected failure"
            raise RuntimeError(msg)
        return real(log, filt, strategy, tuning, **kw)

    monkeypatch.setattr(estwork.replay, "replay", flaky)


def _counting_replay(monkeypatch: pytest.MonkeyPatch, calls: list[str]) -> None:
    real = estwork.replay.replay

    def counted(log: Any, filt: Any, strategy: str, tuning: Any, **kw: Any) -> Any:
        calls.append(strategy)
        return real(log, filt, strategy, tuning, **kw)

    monkeypatch.setattr(estwork.replay, "replay", counted)


def test_failing_job_is_recorded_and_the_resume_equals_an_uninterrupted_compare(
    short_bag: Path, tmp_path: Path, reference: CompareResult, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "cmp"
    calls: list[str] = []
    with monkeypatch.context() as m:
        _failing_replay(m, calls)
        first = run_compare(small_spec(short_bag), out)
    assert len(calls) == 4 and len(first.failed) == 1
    (bad,) = first.failed
    bad_dir = out / "jobs" / bad
    assert sorted(p.name for p in bad_dir.iterdir()) == ["error.json"]  # no marker, no partial run
    doc = json.loads((bad_dir / "error.json").read_text())
    assert doc["error"] == "RuntimeError: injected failure"
    assert doc["params"]["oosm"] == "reprocess" and doc["params"]["measurement.position_std_m"] == 0.02
    row = first.results.set_index("job_id").loc[bad]
    assert row["status"] == "failed" and "injected failure" in row["error"]
    assert not is_complete(out, "compare")
    assert (read_marker(out) or {}).get("failed") == 1
    finished = {j: (out / "jobs" / j / MARKER).stat().st_mtime_ns for j in first.job_ids if j != bad}

    calls.clear()
    _counting_replay(monkeypatch, calls)
    second = run_compare(small_spec(short_bag), out)
    assert calls == ["reprocess"]  # only the failed job ran again
    assert second.ran == (bad,) and set(second.skipped) == set(finished) and not second.failed
    assert {j: (out / "jobs" / j / MARKER).stat().st_mtime_ns for j in finished} == finished
    assert is_complete(out / "jobs" / bad, "run") and not (out / "jobs" / bad / "error.json").exists()
    assert is_complete(out, "compare")
    pd.testing.assert_frame_equal(comparable(second.results), comparable(reference.results))
    pd.testing.assert_frame_equal(
        comparable(pd.read_parquet(out / "results.parquet")), comparable(reference.results)
    )

    calls.clear()
    third = run_compare(small_spec(short_bag), out)
    assert calls == [] and third.ran == () and len(third.skipped) == 4


@pytest.mark.parametrize(
    ("name", "damage"),
    [
        ("metrics.json", "garbage"),
        ("estimates.parquet", "truncated"),
        ("innovations.parquet", "deleted"),
    ],
)
def test_a_job_whose_files_were_damaged_runs_again_on_resume(
    short_bag: Path,
    tmp_path: Path,
    reference: CompareResult,
    monkeypatch: pytest.MonkeyPatch,
    name: str,
    damage: str,
) -> None:
    out = tmp_path / "cmp"
    first = run_compare(small_spec(short_bag), out)
    damaged = first.job_ids[0]
    path = out / "jobs" / damaged / name
    written = path.read_bytes()
    if damage == "deleted":
        path.unlink()
    elif damage == "truncated":
        path.write_bytes(written[: len(written) // 2])
    else:
        path.write_text(damage)
    calls: list[str] = []
    _counting_replay(monkeypatch, calls)
    second = run_compare(small_spec(short_bag), out)
    assert second.ran == (damaged,) and len(calls) == 1 and len(second.skipped) == 3
    assert path.is_file()
    if name == "metrics.json":  # written again: the same numbers, but for the timings
        timing = ("wall_s", "imu_steps_per_s")
        again, before = json.loads(path.read_text()), json.loads(written)
        assert {k: v for k, v in again.items() if k not in timing} == {
            k: v for k, v in before.items() if k not in timing
        }
    else:
        assert path.stat().st_size == len(written)
    assert json.loads((out / "jobs" / damaged / "metrics.json").read_text())["filter"] == "ekf"
    pd.testing.assert_frame_equal(comparable(second.results), comparable(reference.results))


def test_ctrl_c_inside_a_job_leaves_no_partial_folder_and_a_resume_finishes(
    short_bag: Path, tmp_path: Path, reference: CompareResult, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "cmp"
    real = estwork.replay.replay
    seen: list[str] = []

    def interrupted(log: Any, filt: Any, strategy: str, tuning: Any, **kw: Any) -> Any:
        seen.append(strategy)
        if len(seen) == 3:
            raise KeyboardInterrupt
        return real(log, filt, strategy, tuning, **kw)

    with monkeypatch.context() as m:
        m.setattr(estwork.replay, "replay", interrupted)
        with pytest.raises(KeyboardInterrupt):
            run_compare(small_spec(short_bag), out)
    folders = sorted((out / "jobs").iterdir())
    assert len(folders) == 2 and all(is_complete(f, "run") for f in folders)  # the two finished jobs only
    assert not (out / "results.parquet").exists()
    second = run_compare(small_spec(short_bag), out)
    assert len(second.ran) == 2 and len(second.skipped) == 2
    pd.testing.assert_frame_equal(comparable(second.results), comparable(reference.results))


def test_two_local_processes_give_the_same_results_as_one(
    short_bag: Path, tmp_path: Path, reference: CompareResult, monkeypatch: pytest.MonkeyPatch
) -> None:
    import concurrent.futures

    submitted: list[str] = []

    class CountingPool(concurrent.futures.ProcessPoolExecutor):
        """The real pool, counting what is handed to its processes."""

        def submit(self, fn: Any, /, *args: Any, **kwargs: Any) -> Any:
            submitted.append(fn.__name__)
            return super().submit(fn, *args, **kwargs)

    monkeypatch.setattr(concurrent.futures, "ProcessPoolExecutor", CountingPool)
    result = run_compare(small_spec(short_bag), tmp_path / "cmp", jobs=2)
    assert len(result.ran) == 4 and not result.failed
    assert len(submitted) >= 2 and set(submitted) == {"_execute_in_worker"}  # the jobs ran in the pool
    pd.testing.assert_frame_equal(comparable(result.results), comparable(reference.results))


def test_a_dask_local_cluster_gives_the_same_results_as_local_processes(
    short_bag: Path, tmp_path: Path, reference: CompareResult
) -> None:
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        result = run_compare(
            small_spec(short_bag), tmp_path / "cmp", executor="dask", scheduler=cluster.scheduler_address
        )
        remote = completed_on(cluster, "estwork-job")
    assert len(result.ran) == 4 and not result.failed
    assert remote >= 2  # the jobs ran on the cluster's workers, not here
    pd.testing.assert_frame_equal(comparable(result.results), comparable(reference.results))


def test_the_report_gets_every_finished_run(
    short_bag: Path, tmp_path: Path, reference: CompareResult, monkeypatch: pytest.MonkeyPatch
) -> None:
    got: dict[str, Any] = {}

    def write_report(runs: list[Path], out: Path, *, title: str, force: bool = False) -> Path:
        got.update(runs=runs, out=out, title=title, force=force)
        out.mkdir(parents=True, exist_ok=True)
        (out / "index.html").write_text("<html></html>")
        return out / "index.html"

    fake = types.ModuleType("estwork.report.build")
    fake.__spec__ = importlib.machinery.ModuleSpec("estwork.report.build", None)
    fake.write_report = write_report  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "estwork.report.build", fake)
    out = tmp_path / "cmp"
    result = run_compare(small_spec(short_bag), out)
    assert result.report == out / "report" / "index.html"
    runs = got["runs"]
    assert sorted(runs) == [out / "jobs" / j for j in sorted(reference.job_ids)]
    spec = small_spec(short_bag)  # the report lists the runs as the compare names them
    oosm = [(read_marker(r) or {})["oosm"] for r in runs]
    assert oosm == sorted(oosm, key=spec.strategies.index) and len(set(oosm)) > 1
    assert got["out"] == out / "report" and "ekf" in got["title"] and got["force"] is True
    assert list(result.runs) == runs  # what the report shows, for a caller that writes its own


def test_the_report_of_a_grid_compare_has_a_column_with_each_runs_grid_value(
    reference: CompareResult,
) -> None:
    md = (reference.out / "report" / "index.md").read_text(encoding="utf-8")
    head, _, *rows = [line for line in md.split("## Runs")[0].splitlines() if line.startswith("| ")]
    cells = [[c.strip() for c in row.strip("|").split("|")] for row in rows]
    column = [c.strip() for c in head.strip("|").split("|")].index("measurement.position_std_m")
    assert [(r[0], r[column]) for r in cells] == [  # the runs as the compare names them, grid in order
        ("ekf/naive", "0.01"),
        ("ekf/naive", "0.02"),
        ("ekf/reprocess", "0.01"),
        ("ekf/reprocess", "0.02"),
    ]
    page = (reference.out / "report" / "index.html").read_text(encoding="utf-8")
    assert "<th>measurement.position_std_m</th>" in page
    assert page.count('<td data-v="0.01">0.01</td>') == 2 and page.count('<td data-v="0.02">0.02</td>') == 2
    titles = re.findall(r"<h3>([^<]+)</h3>", page)  # each run's section names its grid point
    assert len(set(titles)) == 4 and all("measurement.position_std_m = 0.0" in t for t in titles)


def test_a_compare_asked_for_no_report_writes_none_and_lists_its_runs(
    short_bag: Path, tmp_path: Path, reference: CompareResult
) -> None:
    out = tmp_path / "cmp"
    result = run_compare(small_spec(short_bag), out, report=False)
    assert result.report is None and not (out / "report").exists()
    assert sorted(result.runs) == [out / "jobs" / j for j in sorted(reference.job_ids)]
    assert is_complete(out, "compare")


def test_a_log_that_does_not_load_stops_the_compare_before_anything_is_written(
    short_bag: Path, tmp_path: Path
) -> None:
    broken = tmp_path / "broken.bag"
    broken.write_bytes(b"#ROSBAG V2.0\n" + b"\0" * 64)
    spec = small_spec(short_bag)
    from dataclasses import replace

    from estwork.compare import LogSource

    with pytest.raises(DataError):
        run_compare(replace(spec, logs=(*spec.logs, LogSource(broken))), tmp_path / "cmp")
    assert not (tmp_path / "cmp").exists()


def test_an_existing_folder_that_is_not_a_compare_is_refused(short_bag: Path, tmp_path: Path) -> None:
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep")
    with pytest.raises(OutputError, match="exists"):
        run_compare(small_spec(short_bag), out)
    with pytest.raises(OutputError, match="inside the input"):
        run_compare(small_spec(short_bag), short_bag / "cmp")


def test_a_compare_killed_with_sigkill_resumes_without_losing_or_redoing_finished_jobs(
    short_bag: Path, tmp_path: Path, reference: CompareResult
) -> None:
    import os
    import signal
    import subprocess
    import time

    out = tmp_path / "cmp"
    root = Path(__file__).resolve().parents[2]
    cmd = [sys.executable, "-m", "estwork", "compare", str(short_bag), "--filters", "ekf"]
    cmd += ["--oosm", "naive,reprocess", "--grid", str(tmp_path / "grid.toml"), "--init", "truth"]
    cmd += ["-o", str(out), "--quiet"]
    (tmp_path / "grid.toml").write_text("[measurement]\nposition_std_m = [0.01, 0.02]\n")
    env = {**os.environ, "PYTHONPATH": str(root)}
    proc = subprocess.Popen(cmd, cwd=root, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 900  # generous: the first job includes a cold start
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            done = [p for p in (out / "jobs").glob("[!.]*") if is_complete(p, "run")] if out.is_dir() else []
            if done:
                break
            time.sleep(0.05)
        assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    finished = {
        p.name: (p / MARKER).stat().st_mtime_ns
        for p in (out / "jobs").iterdir()
        if is_complete(p, "run") and not p.name.startswith(".")  # a temporary may hold a marker
    }
    assert 1 <= len(finished) < 4
    resumed = run_compare(small_spec(short_bag), out)
    assert set(resumed.skipped) == set(finished) and len(resumed.ran) == 4 - len(finished)
    assert {j: (out / "jobs" / j / MARKER).stat().st_mtime_ns for j in finished} == finished
    assert sorted(p.name for p in (out / "jobs").iterdir()) == sorted(reference.job_ids)  # no temporaries
    pd.testing.assert_frame_equal(comparable(resumed.results), comparable(reference.results))


def _children(pid: int) -> set[int]:
    """The processes whose parent is ``pid`` (Linux ``/proc``)."""
    found = set()
    for status in Path("/proc").glob("[0-9]*/status"):
        try:
            text = status.read_text()
        except OSError:  # ended meanwhile
            continue
        if f"\nPPid:\t{pid}\n" in text:
            found.add(int(status.parent.name))
    return found


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_text(errors="replace")
    except OSError:
        return ""


def _alive(pid: int) -> bool:
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    return "\nState:\tZ" not in text


def _long_compare(tmp_path: Path) -> tuple[subprocess.Popen[bytes], set[int]]:
    """``compare --jobs 2`` of six jobs of a minute or more (four queued), once both workers run."""
    from estwork.io import save
    from estwork.sim.kinematic import SyntheticSpec, synthetic_log

    bag = save(synthetic_log(SyntheticSpec(duration_s=600.0), seed=3), tmp_path / "long.bag", format="ros1")
    root = Path(__file__).resolve().parents[2]
    (tmp_path / "grid.toml").write_text(
        "[measurement]\nposition_std_m = [0.01, 0.02, 0.03, 0.04, 0.05, 0.06]\n"
    )
    cmd = [sys.executable, "-m", "estwork", "compare", str(bag), "--filters", "ukf", "--oosm", "naive"]
    cmd += ["--grid", str(tmp_path / "grid.toml"), "--init", "truth", "--backend", "filterpy"]
    cmd += ["--jobs", "2", "-o", str(tmp_path / "cmp"), "--quiet"]
    env = {**os.environ, "PYTHONPATH": str(root)}
    proc = subprocess.Popen(cmd, cwd=root, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 300
    workers: set[int] = set()
    while len(workers) < 2:  # the pool's two workers have started (not its resource tracker)
        assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
        assert time.monotonic() < deadline, "the compare never started its workers"
        workers = {c for c in _children(proc.pid) if "spawn_main" in _cmdline(c)}
        time.sleep(0.05)
    time.sleep(2.0)  # into their jobs
    return proc, workers


def _assert_gone_within(workers: set[int], seconds: float) -> None:
    start = time.monotonic()
    while any(_alive(w) for w in workers):
        if time.monotonic() - start > seconds:
            for w in workers:
                with contextlib.suppress(OSError):
                    os.kill(w, signal.SIGKILL)
            pytest.fail(f"the workers outlived the compare by more than {seconds:g} s")
        time.sleep(0.1)
    time.sleep(1.0)
    assert not any(_alive(w) for w in workers)  # and none came back for a queued job


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the workers end with their parent on Linux")
def test_the_workers_of_a_compare_killed_outright_end_with_it(tmp_path: Path) -> None:
    """kill -9 of a compare with --jobs 2: its workers stop too, instead of running its jobs for nobody."""
    proc, workers = _long_compare(tmp_path)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    _assert_gone_within(workers, 15.0)
    assert [p.name for p in (tmp_path / "cmp" / "jobs").iterdir()] == []  # they removed their half-done jobs


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the workers' clean stop is Linux's")
def test_a_kill_of_a_compare_stops_its_running_jobs_instead_of_waiting_for_them(tmp_path: Path) -> None:
    """`kill` reaches the compare only (not its workers, as Ctrl-C does): it stops their jobs, in seconds."""
    proc, workers = _long_compare(tmp_path)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)  # not the minute the running jobs would take
    assert (proc.returncode, err.decode()) == (143, "estwork: terminated\n")
    _assert_gone_within(workers, 5.0)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["grid.toml", "long.bag"]  # no job had finished


def test_a_filter_that_needs_an_imu_orientation_the_log_lacks_is_refused_before_any_job(
    tmp_path: Path,
) -> None:
    import dataclasses

    from estwork.errors import FilterError
    from estwork.io import save
    from estwork.sim.kinematic import SyntheticSpec, synthetic_log

    log = synthetic_log(SyntheticSpec(duration_s=1.0), seed=4)
    bare = dataclasses.replace(log, imu=log.imu.drop(columns=["qx", "qy", "qz", "qw"]))
    path = save(bare, tmp_path / "bare.bag", format="ros1")
    from estwork.compare import CompareSpec, LogSource

    spec = CompareSpec(logs=(LogSource(path),), filters=("eskf", "ekf"), strategies=("naive",))
    with pytest.raises(FilterError, match=r"filter 'ekf' takes the attitude .*bare\.bag reports none"):
        run_compare(spec, tmp_path / "cmp")
    assert not (tmp_path / "cmp").exists()


def test_the_run_config_of_a_scaled_grid_job_reads_back_with_its_parameters(
    short_bag: Path, tmp_path: Path
) -> None:
    import dataclasses

    from estwork.compare import parse_grid

    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib

    grid = parse_grid({"measurement": {"position_std_m": {"scale": [2.0]}}}, source="g.toml")
    spec = dataclasses.replace(small_spec(short_bag), strategies=("naive",), grid=grid)
    result = run_compare(spec, tmp_path / "cmp")
    (job_id,) = result.job_ids
    cfg = tomllib.loads((tmp_path / "cmp" / "jobs" / job_id / "config.toml").read_text())
    assert cfg["job_id"] == job_id and cfg["oosm"] == "naive"
    assert cfg["params"]["measurement.position_std_m.scale"] == 2.0
    assert cfg["params"]["measurement.position_std_m"] == 0.02
    assert cfg["tuning"]["measurement"]["position_std_m"] == 0.02
    row = result.results.iloc[0]
    assert row["measurement.position_std_m.scale"] == 2.0 and row["measurement.position_std_m"] == 0.02


def test_results_columns_read_back_from_parquet_unchanged(tmp_path: Path) -> None:
    from estwork.compare.run import _normalise

    table = _normalise(
        pd.DataFrame(
            {
                "job_id": ["a", "b", "c"],
                "flag": [None, False, True],  # a metric some runs lack
                "count": [None, 3, 4],
                "none": [None, None, None],
                "error": ["", "x", ""],
            }
        )
    )
    assert str(table["flag"].dtype) == "boolean" and table["count"].dtype == "float64"
    table.to_parquet(tmp_path / "t.parquet", index=False)
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "t.parquet"), table)


def test_a_filter_that_a_strategy_of_the_compare_cannot_take_is_refused_before_any_job(
    short_bag: Path, tmp_path: Path
) -> None:
    from estwork.compare import CompareSpec, LogSource
    from estwork.errors import OosmError

    spec = CompareSpec(logs=(LogSource(short_bag),), filters=("ekf", "ukf"), strategies=("naive", "larsen"))
    with pytest.raises(
        OosmError, match=r"filter 'ukf' with --oosm larsen: .*linearised.*a compare of their own"
    ):
        run_compare(spec, tmp_path / "cmp")
    assert not (tmp_path / "cmp").exists()  # nothing ran


def test_the_workers_of_a_compare_say_nothing_the_compare_has_said(tmp_path: Path) -> None:
    """A log's warnings come once, as estwork's lines, with --jobs 2 as with one process."""
    from estwork.io import save
    from estwork.sim.kinematic import SyntheticSpec, synthetic_log

    folder = save(synthetic_log(SyntheticSpec(duration_s=2.0), seed=8), tmp_path / "euroc", format="euroc")
    with (folder / "mav0" / "imu0" / "data.csv").open("a") as fh:
        fh.write("junk,row\n")  # dropped with a warning at every load
    root = Path(__file__).resolve().parents[2]
    cmd = [
        sys.executable,
        "-m",
        "estwork",
        "compare",
        str(folder),
        "--filters",
        "ekf,eskf",
        "--oosm",
        "naive",
    ]
    cmd += ["--jobs", "2", "-o", str(tmp_path / "cmp"), "--quiet"]
    done = subprocess.run(
        cmd,
        cwd=root,
        env={**os.environ, "PYTHONPATH": str(root)},
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    lines = [ln for ln in done.stderr.splitlines() if ln.strip()]
    dropped = [ln for ln in lines if "dropped 1 row(s)" in ln]
    assert len(dropped) == 1 and dropped[0].startswith("estwork: warning:"), lines
    assert all(ln.startswith("estwork:") for ln in lines), lines  # no Python warning with its source line


def test_a_folder_that_appears_while_the_compare_is_planned_is_not_written_into(
    short_bag: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import estwork.compare.run as run_module
    from estwork.compare import CompareSpec, LogSource
    from estwork.errors import OutputError

    out = tmp_path / "cmp"
    plan = run_module.plan_compare

    def plan_while_another_program_takes_the_path(spec: CompareSpec) -> object:
        jobs = plan(spec)
        out.mkdir()
        (out / "thesis.txt").write_text("precious")
        return jobs

    monkeypatch.setattr(run_module, "plan_compare", plan_while_another_program_takes_the_path)
    spec = CompareSpec(logs=(LogSource(short_bag),), filters=("ekf",), strategies=("naive",))
    with pytest.raises(OutputError, match="did not write"):
        run_compare(spec, out)
    assert sorted(p.name for p in out.iterdir()) == ["thesis.txt"]
