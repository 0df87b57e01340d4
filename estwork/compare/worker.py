"""One job of a compare, run where an executor puts it: a process, a thread or a Dask worker.

A job writes its own folder ``JOBS/<job_id>/`` and nothing else:

- finished (``ok``, or ``diverged`` with the estimates up to the divergence): a run folder
  written through :func:`estwork.outputs.atomic_dir` (kind ``run``), whose marker carries the
  job id; an interruption leaves no folder, or the previous one, never a half-written one;
- failed: the folder holds only ``error.json`` ``{"error": ..., "params": ..., "job_id": ...}``
  and no complete marker, so that a resume runs the job again.
"""

from __future__ import annotations

import functools
import json
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from estwork.compare.jobs import Job, log_fingerprint
from estwork.compare.spec import LogSource
from estwork.errors import DataError
from estwork.io.log import Log
from estwork.outputs import atomic_dir, is_complete, read_marker, write_atomic_text

__all__ = ["ERROR_FILE", "JobOutcome", "execute_job", "is_done"]

ERROR_FILE = "error.json"
"""What a failed job leaves in its folder."""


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


def is_done(job_dir: Path, job_id: str) -> bool:
    """Whether ``job_dir`` holds the complete run of this job (a resume skips it)."""
    if not is_complete(job_dir, "run"):
        return False
    marker = read_marker(job_dir) or {}
    return marker.get("job_id") == job_id


@functools.lru_cache(maxsize=4)
def _load(source: LogSource) -> Log:
    """Logs are loaded once per worker process (the load cache makes the first load cheap too)."""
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


def _write_run(job_dir: Path, job: Job, est: Any, config: dict[str, Any], result: dict[str, Any]) -> None:
    from estwork.replay.rundir import write_run

    marker = {
        "filter": job.filter_name,
        "oosm": job.strategy,
        "log": str(job.params.get("log", job.log.path)),
        "job_id": job.job_id,
    }
    with atomic_dir(job_dir, "run", marker=marker) as tmp:
        write_run(tmp, est, config, result)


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
        _write_run(job_dir, job, kept, config, partial)
        return JobOutcome(job.job_id, "diverged", str(err))
    est = with_nees(est, log.truth)
    _write_run(job_dir, job, est, config, metrics(est, log.truth))
    return JobOutcome(job.job_id, "ok")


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
