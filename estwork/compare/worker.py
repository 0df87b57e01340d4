"""One job of a compare, run where an executor puts it: a process, a thread or a Dask worker.

A job writes its own folder ``JOBS/<job_id>/`` and nothing else:

- finished (``ok``, or ``diverged`` with the estimates up to the divergence): a run folder
  written through :func:`estwork.outputs.atomic_dir` (kind ``run``), whose marker carries the
  job id and the digest of its ``metrics.json``; an interruption leaves no folder, or the
  previous one, never a half-written one;
- failed: the folder holds only ``error.json`` ``{"error": ..., "params": ..., "job_id": ...}``
  and no complete marker, so that a resume runs the job again.

Jobs that differ only in their noise tuning (same log, filter, strategy, options, init, a
compiled backend) form a group (:func:`group_jobs`) that :func:`execute_group` replays in
one batched kernel pass (:func:`estwork.fast.sweep.replay_batch`) where a batched kernel
exists; each job still writes its own folder, with the estimates its own replay gives.
"""

from __future__ import annotations

import copy
import functools
import json
import traceback
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from estwork.compare.jobs import Job, log_fingerprint
from estwork.compare.spec import LogSource
from estwork.errors import DataError, DataWarning
from estwork.io.log import Log
from estwork.outputs import is_complete, read_marker, write_atomic_text
from estwork.replay.rundir import FILES_DIGEST, changed_files, file_digest

__all__ = ["ERROR_FILE", "MAX_GROUP", "JobOutcome", "execute_group", "execute_job", "group_jobs", "is_done"]

ERROR_FILE = "error.json"
"""What a failed job leaves in its folder."""

MAX_GROUP = 64
"""Most jobs in one batched group."""

GROUP_BYTES = 1 << 30
"""Memory the per-tuning outputs of one batched pass may take [bytes]; larger groups are split."""

_BATCH_BACKENDS = ("fast", "auto")


@dataclass(frozen=True, slots=True)
class JobOutcome:
    """What became of one job.

    Attributes:
        job_id: The job.
        status: ``ok``, ``diverged`` (a complete run up to the divergence) or ``failed``.
        error: The error message (``diverged`` and ``failed``), else "".
    """

    job_id: str
    status: str
    error: str = ""


def read_json_dict(path: Path) -> dict[str, Any] | None:
    """A JSON object from ``path``, or None when it is missing, unreadable or not an object."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


METRICS_DIGEST = "metrics_sha256"
"""Marker field of a job folder: the SHA-256 of its ``metrics.json`` as the job wrote it."""


def is_done(job_dir: Path, job_id: str) -> bool:
    """Whether ``job_dir`` holds the complete run of this job (a resume skips it).

    A job folder with a file that changed or went missing after the job wrote it (its
    digest in the marker no longer matches; folders of earlier versions hold the digest of
    ``metrics.json`` only, or none, and then ``metrics.json`` must be a JSON object) is not
    done: a resume runs the job again and replaces the folder, so that a damaged file never
    reaches the results table or the report.
    """
    if not is_complete(job_dir, "run"):
        return False
    marker = read_marker(job_dir) or {}
    if marker.get("job_id") != job_id:
        return False
    files = marker.get(FILES_DIGEST)
    if isinstance(files, dict) and files:
        return not changed_files(job_dir, marker)
    if METRICS_DIGEST in marker:
        return bool(file_digest(job_dir / "metrics.json") == marker[METRICS_DIGEST])
    return read_json_dict(job_dir / "metrics.json") is not None


@functools.lru_cache(maxsize=4)
def _load(source: LogSource) -> Log:
    """Logs are loaded once per worker process (the load cache makes the first load cheap too).

    Quietly: the compare said what the log's warnings are when it loaded every log to plan
    its jobs, and each worker would say them again.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DataWarning)
        return source.load()


def _config(job: Job) -> dict[str, Any]:
    """The run's ``config.toml``: what ``estwork replay`` records, plus the job's identity."""
    from estwork.replay import DEFAULT_BACKEND

    log = _load(job.log)
    tuning = job.tuning
    return {
        "command": job.command,
        "job_id": job.job_id,
        "log": str(job.params.get("log", job.log.path)),
        "log_sha256": job.log_sha256,
        "filter": job.filter_name,
        "oosm": job.strategy,
        "oosm_options": job.strategy_options,
        "init": job.init or ("config" if tuning["initial"]["x0"] else "data"),
        "imu_topic": log.meta.imu_topic,
        "pose_topic": log.meta.pose_topic,
        "truth": log.meta.truth_topic,
        "pose_time_offset_s": job.log.pose_time_offset_s,
        "backend": job.backend or DEFAULT_BACKEND,
        "params": {k: v for k, v in job.params.items() if v is not None},
        "tuning": tuning,
    }


def _write_run(
    job_dir: Path,
    job: Job,
    est: Any,
    config: dict[str, Any],
    result: dict[str, Any],
    log: Log,
) -> None:
    """The job's run folder, as ``estwork replay`` writes it (the truth at the online stamps
    included, so that its report draws the truth and the errors)."""
    truth = log.truth
    from estwork.eval.metrics import truth_at_estimates
    from estwork.replay.rundir import write_run

    at = truth_at_estimates(truth, est.states.index) if truth is not None and len(truth) else None
    marker: dict[str, Any] = {
        "filter": job.filter_name,
        "oosm": job.strategy,
        "log": str(job.params.get("log", job.log.path)),
        "job_id": job.job_id,
    }
    # the marker, written last, holds every file's digest (FILES_DIGEST, which is_done checks)
    write_run(job_dir, est, config, result, truth_at=at, marker=marker, attitude_wb=log.imu)


def _finish(job: Job, job_dir: Path, log: Log, est: Any) -> JobOutcome:
    """Score a job's estimates against the truth and write its run folder."""
    from estwork.eval import metrics, with_nees

    est = with_nees(est, log.truth)
    _write_run(job_dir, job, est, _config(job), metrics(est, log.truth), log)
    return JobOutcome(job.job_id, "ok")


def _run(job: Job, job_dir: Path) -> JobOutcome:
    from estwork.eval import metrics, with_nees
    from estwork.filters import make_filter
    from estwork.oosm import strategy_options
    from estwork.replay import DivergenceError, replay

    log = _load(job.log)
    if log_fingerprint(log) != job.log_sha256:
        msg = f"{job.log.path} changed since the compare was planned; start the compare again"
        raise DataError(msg)
    tuning = job.resolved_tuning()
    options = strategy_options(job.strategy, job.strategy_options)
    filt = make_filter(job.filter_name, tuning)
    config = _config(job)
    try:
        est = replay(
            log, filt, job.strategy, tuning, init=job.init, strategy_options=options, backend=job.backend
        )
    except DivergenceError as err:
        kept = with_nees(err.estimates, log.truth)
        partial = metrics(kept, log.truth)
        partial["diverged"] = str(err)
        _write_run(job_dir, job, kept, config, partial, log)
        return JobOutcome(job.job_id, "diverged", str(err))
    return _finish(job, job_dir, log, est)


def execute_job(job: Job, jobs_dir: Path) -> JobOutcome:
    """Run one job into ``jobs_dir/<job_id>/`` (skipped when that folder already holds it).

    Any ``Exception`` of the job is recorded in ``error.json`` and returned as ``failed``;
    ``KeyboardInterrupt`` and other ``BaseException`` propagate, leaving no partial folder.

    Args:
        job: The job.
        jobs_dir: The compare's ``jobs`` folder.

    Returns:
        The outcome; ``ok`` or ``diverged`` for a job found already done.
    """
    job_dir = Path(jobs_dir) / job.job_id
    if is_done(job_dir, job.job_id):
        return JobOutcome(job.job_id, "ok")
    try:
        return _run(job, job_dir)
    except Exception as err:  # recorded, the compare goes on
        return _failed(job, job_dir, err)


def _failed(job: Job, job_dir: Path, err: Exception) -> JobOutcome:
    """Record a job's error in its folder (no complete marker: a resume runs it again)."""
    text = f"{type(err).__name__}: {err}"
    doc = {
        "error": text,
        "params": job.params,
        "job_id": job.job_id,
        "traceback": traceback.format_exc(),
    }
    job_dir.mkdir(parents=True, exist_ok=True)
    write_atomic_text(job_dir / ERROR_FILE, json.dumps(doc, indent=1, sort_keys=True, default=str) + "\n")
    return JobOutcome(job.job_id, "failed", text)


def _noise_free(tuning: dict[str, Any]) -> str:
    """A job's tuning without its noise blocks, as canonical JSON (the part a batch shares)."""
    rest = copy.deepcopy(tuning)
    rest.pop("process", None)
    rest.pop("measurement", None)
    return json.dumps(rest, sort_keys=True, default=str)


def _group_key(job: Job) -> tuple[str, ...] | None:
    """What the jobs of one batched group share, or None for a job that runs alone."""
    if job.backend not in _BATCH_BACKENDS:
        return None
    from estwork.fast.batch_api import has_batch_kernel  # numba loads only for a compiled backend

    if not has_batch_kernel(job.filter_name, job.strategy):
        return None
    return (
        repr(job.log),
        job.log_sha256,
        job.filter_name,
        job.strategy,
        json.dumps(job.strategy_options, sort_keys=True, default=str),
        str(job.init),
        job.backend,
        _noise_free(job.tuning),
    )


def group_jobs(jobs: Sequence[Job]) -> list[list[Job]]:
    """The jobs in groups that one batched pass can run (at most :data:`MAX_GROUP`), others alone.

    Groups keep the jobs' order (the first job of each group in order of appearance).
    """
    groups: dict[object, list[Job]] = {}
    for k, job in enumerate(jobs):
        key = _group_key(job)
        bucket = groups.setdefault(k if key is None else key, [])
        if len(bucket) >= MAX_GROUP:
            bucket = groups.setdefault((key, k), [])
        bucket.append(job)
    return list(groups.values())


def execute_group(jobs: Sequence[Job], jobs_dir: Path) -> list[JobOutcome]:
    """Run a group of jobs (:func:`group_jobs`), in one batched pass where it can.

    Every job gets the outcome and the folder that :func:`execute_job` would give it: a job
    the batch could not run to the end (it diverged) is replayed alone, and a group the
    batch cannot take at all runs job by job.

    Args:
        jobs: Jobs that differ only in their noise tuning (or one job).
        jobs_dir: The compare's ``jobs`` folder.

    Returns:
        One outcome per job, in the order given.
    """
    todo = [j for j in jobs if not is_done(Path(jobs_dir) / j.job_id, j.job_id)]
    done = {j.job_id: JobOutcome(j.job_id, "ok") for j in jobs if j not in todo}
    if len(todo) >= 2 and _group_key(todo[0]) is not None:
        done |= _execute_batched(todo, Path(jobs_dir))
    return [done[j.job_id] if j.job_id in done else execute_job(j, jobs_dir) for j in jobs]


def _execute_batched(jobs: Sequence[Job], jobs_dir: Path) -> dict[str, JobOutcome]:
    """The outcomes of the jobs one batched pass ran to the end (the rest are left to run alone)."""
    from estwork.fast.sweep import can_batch, replay_batch
    from estwork.oosm import strategy_options

    first = jobs[0]
    try:
        log = _load(first.log)
        if log_fingerprint(log) != first.log_sha256:
            return {}  # execute_job reports it, job by job
        tunings = [j.resolved_tuning() for j in jobs]
        if not can_batch(first.filter_name, first.strategy, tunings):
            return {}
        options = strategy_options(first.strategy, first.strategy_options)
    except Exception:  # each job meets the error again alone and records it
        return {}
    per_tuning_bytes = 8 * (2 * 9 + 36 + 16) * max(len(log.imu), 1)
    chunk = max(1, min(len(jobs), GROUP_BYTES // per_tuning_bytes))
    out: dict[str, JobOutcome] = {}
    for lo in range(0, len(jobs), chunk):
        part = list(jobs[lo : lo + chunk])
        try:
            estimates = replay_batch(
                log,
                first.filter_name,
                first.strategy,
                tunings[lo : lo + chunk],
                init=first.init,
                strategy_options=options,
            )
        except Exception:  # left to the single path, which records it per job
            continue
        for job, est in zip(part, estimates, strict=True):
            if est is None:
                continue
            job_dir = jobs_dir / job.job_id
            try:
                out[job.job_id] = _finish(job, job_dir, log, est)
            except Exception as err:  # recorded, the compare goes on
                out[job.job_id] = _failed(job, job_dir, err)
    return out
