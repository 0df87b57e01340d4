"""Where the jobs of a compare run: local processes, or a Dask cluster (DESIGN §11).

Both executors run :func:`estwork.compare.worker.execute_group` on each group of jobs
(:func:`~estwork.compare.worker.group_jobs`: jobs that differ only in noise share one
batched kernel pass, the others run alone) and hand every outcome to a callback as it
arrives; the jobs write their own folders, so the results do not depend on the executor,
the number of workers, or the order in which jobs finish.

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
from types import TracebackType
from typing import Any, TypeVar

from estwork.compare.jobs import Job
from estwork.compare.worker import JobOutcome, execute_group, group_jobs
from estwork.errors import ConfigError

__all__ = ["EXECUTORS", "DaskPool", "check_executor", "run_jobs"]

EXECUTORS = ("local", "dask")
"""Executor names accepted by :func:`run_jobs` and ``estwork compare --executor``."""

OnDone = Callable[[JobOutcome], None]


def _local(jobs: Sequence[Job], jobs_dir: Path, workers: int, on_done: OnDone) -> None:
    groups = group_jobs(jobs)
    if workers == 1 or len(groups) <= 1:
        for group in groups:
            for outcome in execute_group(group, jobs_dir):
                on_done(outcome)
        return
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=min(workers, len(groups)), mp_context=context)
    try:
        pending = {pool.submit(execute_group, group, jobs_dir) for group in groups}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                for outcome in future.result():
                    on_done(outcome)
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
            client.submit(execute_group, group, jobs_dir, key=f"estwork-job-{group[0].job_id}", pure=False)
            for group in group_jobs(jobs)
        ]
        try:
            for future in as_completed(futures):
                for outcome in future.result():
                    on_done(outcome)
        finally:
            client.cancel(futures)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


_Shared = TypeVar("_Shared")
_Item = TypeVar("_Item")
_Out = TypeVar("_Out")


class DaskPool:
    """A ``dask.distributed`` client held open over many rounds of tasks (``estwork tune``'s gradients).

    ``with DaskPool(scheduler, workers) as pool: pool.map(fn, shared, items)`` runs
    ``fn(shared, item)`` for every item on the cluster, in order; ``shared`` (the logs) is
    sent to the workers once and kept there.

    Args:
        scheduler: Address of a running Dask scheduler (``tcp://HOST:8786``), or None for a
            ``LocalCluster`` of ``workers`` single-threaded processes.
        workers: LocalCluster workers (ignored with a scheduler).
    """

    def __init__(self, scheduler: str | None, workers: int) -> None:
        check_executor("dask", workers, scheduler)
        self.scheduler = scheduler
        self.workers = workers
        self._client: Any = None
        self._cluster: Any = None
        self._shared: dict[int, tuple[object, Any]] = {}

    def __enter__(self) -> DaskPool:
        self._client, self._cluster = _dask_client(self.scheduler, self.workers)
        return self

    def __exit__(
        self, kind: type[BaseException] | None, err: BaseException | None, tb: TracebackType | None
    ) -> None:
        self._shared.clear()
        if self._client is not None:
            self._client.close()
        if self._cluster is not None:
            self._cluster.close()
        self._client = self._cluster = None

    @property
    def n_workers(self) -> int:
        """Worker threads the cluster has now (at least 1)."""
        if self._client is None:
            return 1
        threads: dict[str, int] = self._client.nthreads()
        return max(1, sum(threads.values()))

    def map(
        self, fn: Callable[[_Shared, _Item], _Out], shared: _Shared, items: Sequence[_Item]
    ) -> list[_Out]:
        """``[fn(shared, item) for item in items]``, run on the cluster.

        Raises:
            RuntimeError: The pool is used outside its ``with`` block.
        """
        if self._client is None:
            msg = "DaskPool.map needs the pool opened with 'with DaskPool(...) as pool'"
            raise RuntimeError(msg)
        key = id(shared)
        if key not in self._shared:  # keep the object alive, so that its id is not reused
            self._shared[key] = (shared, self._client.scatter(shared, broadcast=True))
        future = self._shared[key][1]
        futures = [self._client.submit(fn, future, item, pure=False) for item in items]
        try:
            out: list[_Out] = self._client.gather(futures)
        finally:
            self._client.cancel(futures)
        return out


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
