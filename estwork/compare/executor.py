"""Where the jobs of a compare run: local processes, or a Dask cluster (DESIGN §11).

Both executors run :func:`estwork.compare.worker.execute_job` on each job and hand every
outcome to a callback as it arrives; the jobs write their own folders, so the results do not
depend on the executor, the number of workers, or the order in which jobs finish.

- ``local``: ``workers == 1`` runs the jobs one after the other in this process; more use a
  :class:`concurrent.futures.ProcessPoolExecutor` (spawned processes, so that nothing of this
  process's threads is inherited).
- ``dask``: a ``dask.distributed`` client on ``scheduler`` (``tcp://HOST:PORT``), or on a
  ``LocalCluster`` of ``workers`` single-threaded processes when no address is given.  The
  log paths must be readable by the workers (a shared file system on a real cluster).
  Install with ``pip install estwork[dask]``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from estwork.compare.jobs import Job
from estwork.compare.worker import JobOutcome, execute_job
from estwork.errors import ConfigError

__all__ = ["EXECUTORS", "check_executor", "run_jobs"]

EXECUTORS = ("local", "dask")
"""Executor names accepted by :func:`run_jobs` and ``estwork compare --executor``."""

OnDone = Callable[[JobOutcome], None]


def _local(jobs: Sequence[Job], jobs_dir: Path, workers: int, on_done: OnDone) -> None:
    if workers == 1 or len(jobs) <= 1:
        for job in jobs:
            on_done(execute_job(job, jobs_dir))
        return
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=context)
    try:
        pending = {pool.submit(execute_job, job, jobs_dir) for job in jobs}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                on_done(future.result())
    finally:  # Ctrl-C: nothing new starts; the running jobs leave no partial folder
        pool.shutdown(wait=True, cancel_futures=True)


def _distributed() -> Any:
    """``dask.distributed``, imported only when asked for (an optional extra, untyped here)."""
    import importlib

    try:
        return importlib.import_module("distributed")
    except ImportError as err:
        msg = "--executor dask needs dask.distributed: pip install 'estwork[dask]'"
        raise ConfigError(msg) from err


def _dask_client(scheduler: str | None, workers: int) -> tuple[Any, Any]:
    dist = _distributed()
    if scheduler:
        try:
            return dist.Client(scheduler, timeout="30s"), None
        except OSError as err:
            msg = f"cannot reach the Dask scheduler at {scheduler!r}: {err}"
            raise ConfigError(msg) from None
    cluster = dist.LocalCluster(
        n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
    )
    return dist.Client(cluster), cluster


def _dask(jobs: Sequence[Job], jobs_dir: Path, workers: int, scheduler: str | None, on_done: OnDone) -> None:
    as_completed = _distributed().as_completed
    client, cluster = _dask_client(scheduler, workers)
    try:
        futures = [
            client.submit(execute_job, job, jobs_dir, key=f"estwork-job-{job.job_id}", pure=False)
            for job in jobs
        ]
        try:
            for future in as_completed(futures):
                on_done(future.result())
        finally:
            client.cancel(futures)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def check_executor(executor: str, workers: int, scheduler: str | None) -> None:
    """Refuse executor settings before any work starts.

    Raises:
        ConfigError: Unknown executor, ``workers < 1``, a scheduler without ``dask``, or
            ``dask`` chosen where dask.distributed is not installed.
    """
    if executor not in EXECUTORS:
        msg = f"unknown executor {executor!r}; choose one of {list(EXECUTORS)}"
        raise ConfigError(msg)
    if workers < 1:
        msg = f"the number of parallel jobs must be at least 1, got {workers}"
        raise ConfigError(msg)
    if scheduler and executor != "dask":
        msg = "a scheduler address needs --executor dask"
        raise ConfigError(msg)
    if executor == "dask":
        import importlib.util

        if importlib.util.find_spec("distributed") is None:
            msg = "--executor dask needs dask.distributed: pip install 'estwork[dask]'"
            raise ConfigError(msg)


def run_jobs(
    jobs: Sequence[Job],
    jobs_dir: Path,
    *,
    executor: str = "local",
    workers: int = 1,
    scheduler: str | None = None,
    on_done: OnDone | None = None,
) -> list[JobOutcome]:
    """Run the jobs on an executor.

    Args:
        jobs: The jobs to run (finished ones already left out).
        jobs_dir: The compare's ``jobs`` folder; each job writes ``jobs_dir/<job_id>/``.
        executor: ``local`` or ``dask``.
        workers: Local processes, or LocalCluster workers (``dask`` without ``scheduler``).
        scheduler: Address of a running Dask scheduler (``tcp://HOST:8786``); ``dask`` only.
        on_done: Called with each outcome as it arrives (progress).

    Returns:
        The outcomes, sorted by job id.

    Raises:
        ConfigError: Unknown executor, ``workers < 1``, ``scheduler`` without ``dask``,
            dask missing, or an unreachable scheduler.
    """
    check_executor(executor, workers, scheduler)
    outcomes: list[JobOutcome] = []

    def collect(outcome: JobOutcome) -> None:
        outcomes.append(outcome)
        if on_done is not None:
            on_done(outcome)

    if not jobs:
        return outcomes
    if executor == "dask":
        _dask(jobs, jobs_dir, workers, scheduler, collect)
    else:
        _local(jobs, jobs_dir, workers, collect)
    return sorted(outcomes, key=lambda o: o.job_id)
