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

import contextlib
import os
import signal
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any, TypeVar

from estwork.compare.jobs import Job
from estwork.compare.worker import JobOutcome, execute_group, group_jobs
from estwork.errors import ConfigError, one_line, show_warning_once
from estwork.lifetime import end_with_parent

__all__ = ["EXECUTORS", "DaskPool", "check_executor", "check_scheduler", "run_jobs"]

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
    pool = ProcessPoolExecutor(
        max_workers=min(workers, len(groups)),
        mp_context=context,
        initializer=_end_with_parent,
        initargs=(os.getpid(),),
    )
    try:
        pending = {pool.submit(_execute_in_worker, group, jobs_dir) for group in groups}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                for outcome in future.result():
                    on_done(outcome)
    except KeyboardInterrupt:  # Ctrl-C reached the workers too; a `kill` of this process only this one
        _stop_workers(pool)
        raise
    finally:  # nothing new starts; the running jobs leave no partial folder
        pool.shutdown(wait=True, cancel_futures=True)


def _stop_workers(pool: Any) -> None:
    """Stop the running jobs of a stopped compare: SIGTERM to each worker (:func:`_parent_gone`).

    Their jobs remove their temporary folders and the workers end, so that a `kill` of the compare
    does not wait for jobs that may take minutes.  ``_processes`` is the pool's own map of its
    worker processes (concurrent.futures has no public one).
    """
    for process in list((getattr(pool, "_processes", None) or {}).values()):
        with contextlib.suppress(OSError, ValueError, AttributeError):
            process.terminate()


class _Worker:
    """A pool worker's state: whether it runs a job now, and whether its compare has gone."""

    in_job = False
    parent_gone = False


_WORKER = _Worker()


def _end_with_parent(parent_pid: int) -> None:
    """Pool worker start-up: on Linux the worker ends when the compare ``parent_pid`` ends.

    A compare stopped normally closes its pool; one killed outright (``kill -9``, out of memory)
    cannot, and its workers would otherwise run its queued jobs for nobody.  The kernel sends
    the worker SIGTERM then (``PR_SET_PDEATHSIG``): a worker between jobs ends at once; one in
    a job stops it as Ctrl-C would (the job removes its temporary folder) and ends, without
    taking the next (:func:`_execute_in_worker`).  Elsewhere nothing changes.
    """
    signal.signal(signal.SIGTERM, _parent_gone)
    if not end_with_parent(parent_pid):  # the compare ended before the worker started
        os._exit(143)
    warnings.showwarning = show_warning_once  # estwork's lines, not Python's with the source


def _parent_gone(signum: int, frame: object) -> None:
    """A pool worker's SIGTERM: its compare has gone (or its pool is closing for good)."""
    del signum, frame
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # the kernel sends it again on each re-parenting
    _WORKER.parent_gone = True
    if not _WORKER.in_job:
        os._exit(143)
    raise KeyboardInterrupt


def _execute_in_worker(group: Sequence[Job], jobs_dir: Path) -> list[JobOutcome]:
    """:func:`~estwork.compare.worker.execute_group` in a pool worker that ends once its compare has gone."""
    try:
        _WORKER.in_job = True
        if _WORKER.parent_gone:
            os._exit(143)
        return execute_group(group, jobs_dir)
    finally:
        _WORKER.in_job = False
        if _WORKER.parent_gone:  # the job has cleaned up: nobody waits for it or for the next one
            os._exit(143)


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
        except (OSError, TypeError, ValueError) as err:  # unreachable; a tls:// without TLS settings
            why = one_line(str(err)) or type(err).__name__
            msg = (
                f"cannot reach the Dask scheduler at {scheduler!r}: {why}; give a running scheduler's "
                f"address, {SCHEDULER_EXAMPLE}"
            )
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
        ConfigError: Unknown executor, ``workers < 1``, a scheduler without ``dask``,
            ``dask`` chosen where dask.distributed is not installed, or a scheduler address
            that dask.distributed cannot parse (:func:`check_scheduler`; nothing connects).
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
        if scheduler is not None:
            check_scheduler(scheduler)


SCHEDULER_EXAMPLE = "tcp://HOST:8786 (e.g. tcp://127.0.0.1:8786)"
"""How a scheduler address looks, for the messages."""


def check_scheduler(address: str) -> None:
    """Refuse a Dask scheduler address that dask.distributed cannot parse, without connecting.

    The address is split as ``dask.distributed`` splits it (``distributed.comm.parse_address``:
    a missing scheme is its default, ``tcp``); the scheme must be one of its registered
    transports, whose backend must yield a host and a port in 1..65535 (``inproc://`` names a
    scheduler in this process and passes as it is).

    Args:
        address: ``tcp://HOST:PORT`` (or ``tls://``, ``ws://`` …; ``HOST:PORT`` means ``tcp``).

    Raises:
        ConfigError: The address is empty, has an unknown scheme, no host, no port or a port
            out of range; the message names the address and shows one that works.
    """
    shown = f"--scheduler {address!r}"
    if not address.strip():
        msg = f"{shown} is empty; give the Dask scheduler's address, {SCHEDULER_EXAMPLE}"
        raise ConfigError(msg)
    comm = _distributed_module("distributed.comm")
    registry = _distributed_module("distributed.comm.registry")
    scheme, loc = comm.parse_address(address)
    try:
        backend = registry.get_backend(scheme)
    except ValueError:
        known = ", ".join(f"{s}://" for s in sorted(registry.backends))
        dashboard = (
            " (http:// is the dashboard's address; the scheduler listens on tcp://, port 8786 by default)"
            if scheme in ("http", "https")
            else ""
        )
        msg = (
            f"{shown} has the scheme {scheme + '://'!r}, which dask.distributed does not know{dashboard}; "
            f"it knows {known}: give {SCHEDULER_EXAMPLE}"
        )
        raise ConfigError(msg) from None
    if scheme == "inproc":  # a scheduler in this process (a LocalCluster without processes)
        return
    try:
        host, port = backend.get_address_host_port(loc)
    except NotImplementedError:
        msg = (
            f"{shown}: an address of scheme {scheme}:// names no host and port that estwork can reach; "
            f"give {SCHEDULER_EXAMPLE}"
        )
        raise ConfigError(msg) from None
    except ValueError as err:
        why = str(err)
        if why.startswith("invalid literal for int()"):
            why = f"its port {loc.rpartition(':')[2]!r} is not a number"
        msg = f"{shown} is not a Dask scheduler address ({why}); give {SCHEDULER_EXAMPLE}"
        raise ConfigError(msg) from None
    if not str(host).strip("[]"):
        msg = f"{shown} names no host; give {SCHEDULER_EXAMPLE}"
        raise ConfigError(msg)
    if not 1 <= int(port) <= 65535:
        msg = f"{shown}: port {port} is out of range (1 to 65535); give {SCHEDULER_EXAMPLE}"
        raise ConfigError(msg)


def _distributed_module(name: str) -> Any:
    """A module of ``dask.distributed`` (present: :func:`check_executor` checked), untyped here."""
    import importlib

    return importlib.import_module(name)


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
