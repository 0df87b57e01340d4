"""``run_compare``: plan the jobs, run those not done yet, tabulate every job, write the report.

The compare folder::

    DIR/.estwork.json        kind "compare"; complete once every job has finished
    DIR/jobs/<job_id>/       one run folder per job, or only error.json for a failed one
    DIR/results.parquet      one row per job: job_id, status, error, parameters, every metric
    DIR/results.csv          the same table as text
    DIR/report/              the report over the finished runs (estwork.report.build)

Running the same compare again resumes it: jobs whose folder holds their complete run are
not run again, failed ones are retried, and the table is rebuilt from the job folders, so it
is the same whichever executor, worker count or sequence of interruptions produced them.
"""

from __future__ import annotations

import importlib
import importlib.util
import json
import math
import shutil
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from estwork import __version__
from estwork.compare.executor import check_executor, run_jobs
from estwork.compare.jobs import Job, expand_jobs
from estwork.compare.spec import CompareSpec
from estwork.compare.worker import ERROR_FILE, JobOutcome, is_done, read_json_dict
from estwork.outputs import MARKER, atomic_file, check_output, read_marker, write_atomic_text

__all__ = ["TIMING_COLUMNS", "CompareResult", "plan_compare", "results_table", "run_compare"]

TIMING_COLUMNS = ("wall_s", "imu_steps_per_s")
"""Results columns that measure the machine, not the estimate (they differ between runs)."""

_DROPPED_METRICS = ("filter", "oosm", "diverged")  # already columns (params, error)


@dataclass(frozen=True, slots=True)
class CompareResult:
    """What a compare did.

    Attributes:
        out: The compare folder.
        results: The results table (as in ``results.parquet``), one row per job, by job id.
        job_ids: Every job of the compare, sorted.
        ran: Jobs run by this call.
        skipped: Jobs found finished in ``out`` and not run again.
        failed: Jobs whose folder holds only ``error.json``.
        report: ``index.html`` of the report, or None when no report was written.
        diverged: Jobs whose filter diverged (complete runs up to the divergence).
        runs: The folders of the finished jobs (ok or diverged) in the order the compare names
            them (log, filter, strategy, grid): what the report shows.
    """

    out: Path
    results: pd.DataFrame
    job_ids: tuple[str, ...]
    ran: tuple[str, ...] = ()
    skipped: tuple[str, ...] = ()
    failed: tuple[str, ...] = ()
    report: Path | None = None
    diverged: tuple[str, ...] = ()
    runs: tuple[Path, ...] = ()


def _check_out(out: Path, spec: CompareSpec) -> None:
    """A new folder, or a compare folder to resume; anything else is refused before the work."""
    marker = read_marker(out) if out.is_dir() else None
    resuming = marker is not None and marker.get("kind") == "compare"
    check_output(
        out,
        inputs=spec.inputs(),
        force=resuming,
        kind="compare",
        exists_hint="compare writes a new folder or resumes one of its own (it has no --force): "
        "choose another path",
    )


def _warn_other_jobs(jobs_dir: Path, planned: Sequence[Job]) -> None:
    """Say so when the folder holds finished jobs this compare does not name (an earlier compare's)."""
    import warnings

    from estwork.errors import DataWarning

    names = {j.job_id for j in planned}
    others = sorted(
        p.name for p in jobs_dir.iterdir() if p.is_dir() and p.name not in names and is_done(p, p.name)
    )
    if others:
        msg = (
            f"{jobs_dir.parent}: {len(others)} finished job(s) in jobs/ belong to another compare "
            f"(e.g. {others[0]}); results.csv and the report list this compare's {len(planned)} job(s) "
            "only, the others stay in jobs/ (give the earlier command again to list them, or use another -o)"
        )
        warnings.warn(msg, DataWarning, stacklevel=3)


def plan_compare(spec: CompareSpec) -> list[Job]:
    """Validate a compare and expand it into jobs, loading every log once.

    Raises:
        ConfigError: Bad lists, tuning files or grid.
        FilterError: Unknown filter.
        OosmError: Unknown strategy.
        DataError: A log that does not load.
    """
    from estwork.errors import FilterError
    from estwork.filters import default_tuning, make_filter

    spec.validate()
    logs = [source.load() for source in spec.logs]
    for source, log in zip(spec.logs, logs, strict=True):
        for name in spec.filters:
            if make_filter(name, default_tuning(name)).needs_orientation and not log.has_orientation:
                msg = (
                    f"filter {name!r} takes the attitude from the IMU's orientation output, and the IMU "
                    f"of {source.path} reports none; leave it out or use eskf / ukf-eskf, which "
                    "integrate the gyro"
                )
                raise FilterError(msg)
    jobs = expand_jobs(spec, logs)
    _check_initial_tables(jobs)
    _check_pairs(jobs)
    _check_kernels(spec)
    return jobs


def _check_kernels(spec: CompareSpec) -> None:
    """Refuse, before any job runs, ``--backend fast`` with a pair no compiled kernel runs.

    Raises:
        FilterError: Naming the pair and what to do.
    """
    if spec.options.backend != "fast":
        return
    from estwork.errors import FilterError
    from estwork.fast.api import has_kernel

    for name in spec.filters:
        for strategy in spec.strategies:
            if not has_kernel(name, strategy):
                msg = (
                    f"--backend fast has no compiled kernel for {name!r} with --oosm {strategy}; use "
                    "--backend auto (compiled where a kernel runs the replay, filterpy elsewhere) or "
                    "leave the pair out"
                )
                raise FilterError(msg)


def _check_pairs(jobs: Sequence[Job]) -> None:
    """Refuse, before any job runs, a filter that a delay strategy of the compare cannot take.

    Each pair's strategy is built on a fresh filter, as a job builds it (``larsen`` and
    ``retrodict`` need a linearised filter, say).

    Raises:
        OosmError: Naming the pair and what the strategy needs.
    """
    from estwork.errors import OosmError
    from estwork.filters import make_filter
    from estwork.oosm import make_strategy, strategy_options
    from estwork.oosm.gate import Gate

    seen: set[tuple[str, str, str]] = set()
    for job in jobs:
        key = (job.filter_name, job.strategy, json.dumps(job.strategy_options, sort_keys=True, default=str))
        if key in seen:
            continue
        seen.add(key)
        tuning = job.resolved_tuning()
        try:
            make_strategy(
                job.strategy,
                make_filter(job.filter_name, tuning),
                Gate(tuning.gate),
                strategy_options(job.strategy, job.strategy_options),
            )
        except OosmError as err:
            msg = (
                f"filter {job.filter_name!r} with --oosm {job.strategy}: {err}; every filter runs with "
                "every strategy of a compare, so give such pairs a compare of their own"
            )
            raise OosmError(msg) from None


def _check_initial_tables(jobs: Sequence[Job]) -> None:
    """Refuse, before any job runs, a tuning whose ``[initial]`` does not fit a filter it is paired with.

    Raises:
        ConfigError: ``x0`` or ``p0_var`` of the wrong length for the job's filter; the
            message names the tuning (``config``) and the filter's layout.
    """
    from estwork.errors import ConfigError
    from estwork.filters import make_filter
    from estwork.replay.init import initial_size_mismatch

    seen: set[tuple[str, str]] = set()
    for job in jobs:
        config = str(job.params.get("config", "default"))
        if (config, job.filter_name) in seen:
            continue
        seen.add((config, job.filter_name))
        tuning = job.resolved_tuning()
        mismatch = initial_size_mismatch(make_filter(job.filter_name, tuning), tuning)
        if mismatch is not None:
            key, given, names = mismatch
            msg = (
                f"tuning {config!r}: [initial] {key} has {given} values, filter "
                f"{job.filter_name!r} needs {len(names)} ({', '.join(names)}); fix the file or "
                "pair it with a filter of that layout"
            )
            raise ConfigError(msg)


def _cell(value: Any) -> Any:
    if isinstance(value, list | tuple | dict):
        return json.dumps(value, sort_keys=True)
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _row(job: Job, jobs_dir: Path) -> dict[str, Any]:
    job_dir = jobs_dir / job.job_id
    row: dict[str, Any] = {"job_id": job.job_id}
    metrics: dict[str, Any] = {}
    if is_done(job_dir, job.job_id):
        metrics = read_json_dict(job_dir / "metrics.json") or {}
        diverged = metrics.get("diverged")
        row["status"] = "diverged" if diverged else "ok"
        row["error"] = str(diverged) if diverged else ""
    elif (job_dir / ERROR_FILE).is_file():
        doc = read_json_dict(job_dir / ERROR_FILE)
        row["status"] = "failed"
        row["error"] = str(doc.get("error", "")) if doc is not None else f"{ERROR_FILE} is unreadable"
    else:
        row["status"] = "missing"
        row["error"] = "not run"
    row |= {k: _cell(v) for k, v in job.params.items()}
    row |= {k: _cell(v) for k, v in sorted(metrics.items()) if k not in _DROPPED_METRICS}
    return row


def results_table(jobs: Sequence[Job], jobs_dir: Path) -> pd.DataFrame:
    """One row per job (sorted by id), read from the job folders.

    Columns: ``job_id``, ``status`` (``ok``, ``diverged``, ``failed`` or ``missing``), ``error``,
    the job's parameters (``log``, ``filter``, ``config``, grid axes, ``oosm``), then every
    metric of ``metrics.json`` (NaN where a run lacks it).
    """
    rows = [_row(job, jobs_dir) for job in sorted(jobs, key=lambda j: j.job_id)]
    columns: dict[str, None] = {}
    for row in rows:
        columns.update(dict.fromkeys(row))
    table = pd.DataFrame(rows, columns=list(columns)).reset_index(drop=True)
    return _normalise(table)


def _normalise(table: pd.DataFrame) -> pd.DataFrame:
    """Column types that survive Parquet unchanged: flags with gaps as nullable booleans,
    numbers with gaps as floats (NaN), everything else as it is."""
    out = table.copy()
    for name in out.columns:
        col = out[name]
        if col.dtype != object:
            continue
        present = [v for v in col if v is not None and not (isinstance(v, float) and math.isnan(v))]
        if present and all(isinstance(v, bool) for v in present):
            out[name] = col.astype("boolean")
        elif present and all(isinstance(v, int | float) and not isinstance(v, bool) for v in present):
            out[name] = pd.to_numeric(col, errors="coerce").astype("float64")
        elif not present:
            out[name] = col.astype("float64")
    return out


def _write_results(table: pd.DataFrame, out: Path) -> None:
    with atomic_file(out / "results.parquet") as tmp:
        table.to_parquet(tmp, index=False)
    with atomic_file(out / "results.csv") as tmp:
        table.to_csv(tmp, index=False)


def _remove_leftovers(jobs_dir: Path) -> None:
    """Temporary job folders of a run that was killed (``kill -9``) before it could clean up.

    A compare folder has one writer at a time: run one compare per folder.
    """
    for tmp in jobs_dir.glob(".*.tmp-*"):
        if tmp.is_dir() and not tmp.is_symlink():
            shutil.rmtree(tmp, ignore_errors=True)


def _missing_folders(folder: Path) -> list[Path]:
    """``folder`` and those of its parents that do not exist yet, deepest first."""
    missing: list[Path] = []
    while not folder.exists() and not folder.is_symlink() and folder != folder.parent:
        missing.append(folder)
        folder = folder.parent
    return missing


def _undo_unused(out: Path, jobs_dir: Path, made: Sequence[Path], *, marker_made: bool) -> None:
    """Remove what this call created for a compare that ran no job (the executor could not start).

    Only when ``jobs_dir`` is still empty: a folder that holds any job's output, and everything
    that existed before this call, stays as it was.
    """
    if jobs_dir not in made or not jobs_dir.is_dir() or any(jobs_dir.iterdir()):
        return
    if marker_made:
        (out / MARKER).unlink(missing_ok=True)
    for folder in made:  # deepest first; rmdir leaves a folder that is not empty
        try:
            folder.rmdir()
        except OSError:
            return


def _write_marker(out: Path, *, complete: bool, jobs: int, failed: int) -> None:
    doc = {"kind": "compare", "complete": complete, "estwork": __version__, "jobs": jobs, "failed": failed}
    write_atomic_text(out / MARKER, json.dumps(doc, indent=1, sort_keys=True) + "\n")


def _grid_rank(job: Job, spec: CompareSpec) -> tuple[int, ...]:
    """Where the job's grid point comes in the grid file: the place of its value on each axis."""
    if spec.grid is None:
        return ()
    ranks = []
    for axis in spec.grid.axes:
        values = [list(v) if isinstance(v, tuple) else v for v in axis.values]
        value = job.params.get(axis.column)
        ranks.append(values.index(value) if value in values else len(values))
    return tuple(ranks)


def _spec_order(planned: Sequence[Job], spec: CompareSpec) -> list[Job]:
    """The jobs in the order the compare names them (log, filter, strategy, then the grid in the
    order of its file), for the report; the results table stays sorted by job id."""

    logs = [str(src) for src in spec.logs]

    def rank(job: Job) -> tuple[int, int, int, tuple[int, ...], str]:
        return (
            logs.index(str(job.log)) if str(job.log) in logs else len(logs),
            spec.filters.index(job.filter_name) if job.filter_name in spec.filters else len(spec.filters),
            spec.strategies.index(job.strategy) if job.strategy in spec.strategies else len(spec.strategies),
            _grid_rank(job, spec),
            json.dumps(job.params, sort_keys=True, default=str),
        )

    return sorted(planned, key=rank)


def _report(runs: Sequence[Path], out: Path, spec: CompareSpec) -> Path | None:
    """The report over the finished runs, when the report module is part of this installation."""
    if not runs or importlib.util.find_spec("estwork.report.build") is None:
        return None
    build = importlib.import_module("estwork.report.build")
    title = f"Compare: {', '.join(spec.filters)} × {', '.join(spec.strategies)} on {len(spec.logs)} log(s)"
    path: Path = build.write_report(list(runs), out / "report", title=title, force=True)
    return path


def run_compare(
    spec: CompareSpec,
    out: Path,
    *,
    jobs: int = 1,
    executor: str = "local",
    progress: bool = False,
    scheduler: str | None = None,
    report: bool = True,
) -> CompareResult:
    """Run (or resume) a compare into ``out``.

    Everything is checked before the first job starts: names, tuning files, grid, every log,
    the executor and the output folder.  A failing job is recorded in its folder and the rest
    go on; run the same compare again to retry the failed jobs only.

    Args:
        spec: The compare.
        out: The compare folder (new, or one written by an earlier run of a compare).
        jobs: Jobs run at once (local processes, or LocalCluster workers).
        executor: ``local`` or ``dask``.
        progress: Show a progress bar over jobs on stderr.
        scheduler: Dask scheduler address (``tcp://HOST:8786``); a LocalCluster when None.
        report: Write ``DIR/report/`` (False: the caller writes its own, as ``estwork demo`` does).

    Returns:
        What was run, skipped and failed, the results table and the report path.

    Raises:
        EstworkError: Invalid input (nothing has run then).
    """
    out = Path(out)
    check_executor(executor, jobs, scheduler)
    _check_out(out, spec)
    planned = plan_compare(spec)
    _check_out(out, spec)  # again: the folder is written in place, and planning loads every log
    jobs_dir = out / "jobs"
    made = _missing_folders(jobs_dir)
    marker_made = not (out / MARKER).exists()
    jobs_dir.mkdir(parents=True, exist_ok=True)
    _remove_leftovers(jobs_dir)
    if not (out / MARKER).is_file() or read_marker(out) is None:
        _write_marker(out, complete=False, jobs=len(planned), failed=0)
    _warn_other_jobs(jobs_dir, planned)
    skipped = tuple(j.job_id for j in planned if is_done(jobs_dir / j.job_id, j.job_id))
    todo = [j for j in planned if j.job_id not in set(skipped)]
    try:
        outcomes = _run_with_progress(todo, jobs_dir, executor, jobs, scheduler, progress, len(skipped))
    except BaseException:  # e.g. an unreachable scheduler: no job ran, leave no new folder behind
        _undo_unused(out, jobs_dir, made, marker_made=marker_made)
        raise
    table = results_table(planned, jobs_dir)
    _write_results(table, out)
    status = dict(zip(table["job_id"], table["status"], strict=True))
    finished = [
        jobs_dir / j.job_id for j in _spec_order(planned, spec) if status[j.job_id] in ("ok", "diverged")
    ]
    failed = tuple(k for k, v in status.items() if v not in ("ok", "diverged"))
    written = _report(finished, out, spec) if report else None
    _write_marker(out, complete=not failed, jobs=len(planned), failed=len(failed))
    return CompareResult(
        out=out,
        results=table,
        job_ids=tuple(j.job_id for j in planned),
        ran=tuple(o.job_id for o in outcomes),
        skipped=skipped,
        failed=failed,
        report=written,
        diverged=tuple(k for k, v in status.items() if v == "diverged"),
        runs=tuple(finished),
    )


def _run_with_progress(
    todo: Sequence[Job],
    jobs_dir: Path,
    executor: str,
    workers: int,
    scheduler: str | None,
    progress: bool,
    skipped: int,
) -> list[JobOutcome]:
    from tqdm import tqdm

    desc = f"compare ({skipped} done before)" if skipped else "compare"
    bar = tqdm(total=len(todo), unit="job", desc=desc, file=sys.stderr, disable=not progress, leave=False)
    failures = 0

    def on_done(outcome: JobOutcome) -> None:
        nonlocal failures
        failures += outcome.status == "failed"
        bar.update(1)
        if failures:
            bar.set_postfix(failed=failures)

    try:
        return run_jobs(
            todo, jobs_dir, executor=executor, workers=workers, scheduler=scheduler, on_done=on_done
        )
    finally:
        bar.close()
