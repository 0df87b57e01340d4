"""The tuning objective: −log L of the replays of every log, with a cache and a log of evaluations.

Every evaluation appends one row to ``evaluations.csv`` (``eval``, the log-values
``log_<name>``, the values ``<name>``, ``neg_loglik``, ``wall_s``, ``status``) as soon as
it is done, so an interrupted tune loses at most the replay in progress: a new
:class:`Objective` on the same file reads the rows back into its cache, keyed by the
parameter vector, and the (deterministic) optimiser runs through them without
replaying.  A replay that diverges scores :data:`DIVERGED_PENALTY`.

Points come in groups (the n points of a forward-difference gradient, the points of
the curvature): :meth:`Objective.evaluate_many` scores a group through
:func:`evaluate_points`, which with a compiled backend runs every point of a group on
one log in one batched kernel pass (:mod:`estwork.fast.sweep`, where one exists for the
filter and strategy), and with a ``pool`` (:class:`estwork.compare.executor.DaskPool`)
splits the group over the cluster's workers.  Every point's value is the same either
way (the batched kernel computes each tuning exactly as it does alone).  Points are
scored on :func:`~estwork.tune.stamp_order.on_time_log` of each log: the same
innovations, without the reruns of late measurements where the strategy allows it.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from estwork.errors import ConfigError
from estwork.eval.likelihood import innovation_loglik
from estwork.filters.tuning import Tuning
from estwork.io.log import Log
from estwork.oosm.base import StrategyOptions
from estwork.replay import DEFAULT_BACKEND, DivergenceError, Estimates, replay
from estwork.tune.params import apply_params
from estwork.tune.stamp_order import on_time_log
from estwork.typing import FloatArray

__all__ = [
    "DIVERGED_PENALTY",
    "Objective",
    "PointContext",
    "PointValue",
    "PointsPool",
    "TuneLog",
    "evaluate_points",
]

DIVERGED_PENALTY = 1.0e12
"""−log L given to a replay that diverged (finite, so that the optimiser can go on)."""

_KEY_DECIMALS = 10
"""Log-parameters are rounded to this many decimals for the cache key."""


@dataclass(frozen=True)
class TuneLog:
    """One log to fit on, with its own base tuning (lever arm, initial state).

    Attributes:
        name: Label (the path as given).
        log: The loaded log.
        tuning: Its resolved tuning before fitting.
    """

    name: str
    log: Log
    tuning: Tuning


@dataclass(frozen=True)
class PointContext:
    """What scoring a point needs besides the point: sent once to every worker of a pool.

    Attributes:
        logs: The logs and their base tunings.
        filter_name: Registered filter.
        strategy: Registered delay strategy.
        names: Short names of the fitted parameters.
        init: ``--init`` of the replays.
        strategy_options: The strategy's options.
        backend: Replay backend.
    """

    logs: tuple[TuneLog, ...]
    filter_name: str
    strategy: str
    names: tuple[str, ...]
    init: str | None
    strategy_options: Mapping[str, Any] | StrategyOptions | None
    backend: str


@dataclass(frozen=True, slots=True)
class PointValue:
    """The score of one point: ``−Σ log L`` (capped at :data:`DIVERGED_PENALTY`), how it went, its cost."""

    neg_loglik: float
    status: str
    wall_s: float


class PointsPool(Protocol):
    """Runs ``fn(shared, item)`` for every item elsewhere (:class:`~estwork.compare.executor.DaskPool`)."""

    @property
    def n_workers(self) -> int:
        """Parallel workers."""
        ...

    def map(
        self,
        fn: Callable[[PointContext, list[FloatArray]], list[PointValue]],
        shared: PointContext,
        items: Sequence[list[FloatArray]],
    ) -> list[list[PointValue]]:
        """``[fn(shared, item) for item in items]``, in order."""
        ...


def _batched(ctx: PointContext, log: TuneLog, tunings: Sequence[Tuning]) -> list[float | None]:
    """Each tuning's log L from one batched pass, None where it must be replayed alone."""
    if ctx.backend not in ("fast", "auto") or len(tunings) < 2:
        return [None] * len(tunings)
    from estwork.fast.sweep import batch_logliks, can_batch  # numba loads only here

    if not can_batch(ctx.filter_name, ctx.strategy, tunings):
        return [None] * len(tunings)
    return batch_logliks(
        log.log, ctx.filter_name, ctx.strategy, tunings, init=ctx.init, strategy_options=ctx.strategy_options
    )


def evaluate_points(ctx: PointContext, thetas: list[FloatArray]) -> list[PointValue]:
    """``−Σ_logs log L`` at each of the log-parameter vectors ``thetas`` (each shape (n,)).

    With the ``fast`` or ``auto`` backend the points of one log run in one batched kernel
    pass where a batched kernel exists; the others (and any point the batch could not run
    to the end) are replayed one by one.  A replay that diverges, or a likelihood that is not
    finite, scores :data:`DIVERGED_PENALTY`.
    """
    start = time.perf_counter()
    n = len(thetas)
    totals = [0.0] * n
    status = ["ok"] * n
    for log in ctx.logs:
        tunings: list[Tuning | None] = []
        for k, theta in enumerate(thetas):
            try:
                tunings.append(apply_params(log.tuning, ctx.names, theta))
            except (ConfigError, ValueError):
                tunings.append(None)  # beyond the range a tuning accepts (a jitter over 1 s)
                status[k] = "out of range"
        valid = [t for t in tunings if t is not None]
        scores = iter(_batched(ctx, log, valid))
        for k, tuning in enumerate(tunings):
            if tuning is None:
                totals[k] += DIVERGED_PENALTY
                continue
            loglik = next(scores)
            value = math.nan if loglik is None else -loglik
            if loglik is None:
                try:
                    est = replay(
                        log.log,
                        ctx.filter_name,
                        ctx.strategy,
                        tuning,
                        init=ctx.init,
                        strategy_options=ctx.strategy_options,
                        backend=ctx.backend,
                    )
                    value = -innovation_loglik(est.innovations)
                except DivergenceError:
                    value, status[k] = DIVERGED_PENALTY, "diverged"
            if not math.isfinite(value):
                value, status[k] = DIVERGED_PENALTY, "not finite"
            totals[k] += value
    wall_s = (time.perf_counter() - start) / max(n, 1)
    return [PointValue(min(t, DIVERGED_PENALTY), s, wall_s) for t, s in zip(totals, status, strict=True)]


def _key(theta: FloatArray) -> tuple[float, ...]:
    return tuple(round(float(t), _KEY_DECIMALS) for t in theta)


class Objective:
    """``θ ↦ −Σ_logs log L(θ)``, the function the optimiser minimises.

    Args:
        logs: The logs and their base tunings.
        filter_name: Registered filter.
        strategy: Registered delay strategy.
        names: Short names of the fitted parameters.
        evaluations: ``evaluations.csv`` to append to (read back first when it exists), or None.
        init: ``--init`` of the replays.
        strategy_options: The strategy's options.
        backend: Replay backend (``filterpy``, or a compiled one).
        on_eval: Called after each new evaluation with its index and ``−log L``.
        pool: Where groups of points are scored in parallel (a Dask cluster), or None: here.
    """

    def __init__(
        self,
        logs: Sequence[TuneLog],
        filter_name: str,
        strategy: str,
        names: Sequence[str],
        *,
        evaluations: Path | None = None,
        init: str | None = None,
        strategy_options: Mapping[str, Any] | StrategyOptions | None = None,
        backend: str = DEFAULT_BACKEND,
        on_eval: Callable[[int, float], None] | None = None,
        pool: PointsPool | None = None,
    ) -> None:
        self.logs = tuple(logs)
        self.filter_name = filter_name
        self.strategy = strategy
        self.names = tuple(names)
        self.init = init
        self.strategy_options = strategy_options
        self.backend = backend
        self.on_eval = on_eval
        self.pool = pool
        self.path = evaluations
        # the points are scored on the logs with their measurements on time where that changes no
        # innovation (reprocess: nothing to rerun); run() replays the logs as recorded
        self.scored_logs = tuple(
            dataclasses.replace(item, log=on_time_log(item.log, item.tuning, strategy, strategy_options))
            for item in self.logs
        )
        self.cache: dict[tuple[float, ...], float] = {}
        self.rows: list[dict[str, Any]] = []
        self.replayed = 0
        self.resumed = 0
        if evaluations is not None and evaluations.is_file():
            self._read_back(evaluations)

    @property
    def header(self) -> list[str]:
        """Columns of ``evaluations.csv``."""
        return [
            "eval",
            *(f"log_{n}" for n in self.names),
            *self.names,
            "neg_loglik",
            "wall_s",
            "status",
        ]

    def _read_back(self, path: Path) -> None:
        """Take the evaluations of ``path`` back; a row an interruption cut short is dropped.

        The file is then rewritten with the good rows only (atomically), so the next row is
        appended on a line of its own; a file that is not this tune's (other columns, not
        text) is removed and the fit starts over.
        """
        good: list[dict[str, Any]] | None = None
        try:
            with path.open(newline="", encoding="utf-8") as fh:
                reader = csv.DictReader(fh)
                if reader.fieldnames == self.header:  # else another tune's file (other parameters)
                    good = [row for row in reader if self._take(row)]
        except (UnicodeDecodeError, csv.Error):
            good = None
        if good is None:
            path.unlink()  # start over
            self.cache.clear()
            return
        self.rows.extend(good)
        tmp = path.with_name(path.name + ".tmp")
        with tmp.open("w", newline="", encoding="utf-8") as fh:
            writer = csv.DictWriter(fh, fieldnames=self.header)
            writer.writeheader()
            writer.writerows(good)
        os.replace(tmp, path)
        self.resumed = len(self.cache)

    def unreproduced(self) -> tuple[int, float, float] | None:
        """The best evaluation read back, scored again: ``(eval, stored, now)`` when the two
        differ (a hand-edited file, or one another problem or estwork version wrote), else None.

        One point is replayed; batched and single scoring agree far inside the 1e-6
        relative tolerance used here.
        """
        best: tuple[float, int, FloatArray] | None = None
        for k, row in enumerate(self.rows):
            value = float(row["neg_loglik"])
            if math.isfinite(value) and value < DIVERGED_PENALTY and (best is None or value < best[0]):
                best = (value, k, np.array([float(row[f"log_{n}"]) for n in self.names]))
        if best is None:
            return None
        stored, k, theta = best
        now = evaluate_points(self.context, [theta])[0].neg_loglik
        if abs(now - stored) <= 1e-6 * max(1.0, abs(stored)):
            return None
        return int(self.rows[k].get("eval", k)), stored, now

    def discard(self) -> None:
        """Forget every evaluation read back and remove the file (the fit starts over)."""
        self.cache.clear()
        self.rows.clear()
        self.resumed = 0
        if self.path is not None:
            self.path.unlink(missing_ok=True)

    def _take(self, row: dict[str, Any]) -> bool:
        """Cache one row read back; False for a row an interruption cut short."""
        try:
            theta = np.array([float(row[f"log_{n}"]) for n in self.names])
            value = float(row["neg_loglik"])
        except (KeyError, ValueError, TypeError):
            return False
        self.cache[_key(theta)] = value
        return True

    def _append(self, row: dict[str, Any]) -> None:
        self.rows.append(row)
        if self.path is None:
            return
        new = not self.path.is_file() or self.path.stat().st_size == 0
        with self.path.open("a", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=self.header)
            if new:
                writer.writeheader()
            writer.writerow(row)
            fh.flush()

    def tuning_for(self, log: TuneLog, theta: FloatArray) -> Tuning:
        """The tuning of ``log`` at the log-parameters ``theta``."""
        return apply_params(log.tuning, self.names, theta)

    def run(self, log: TuneLog, theta: FloatArray) -> Estimates:
        """Replay one log at ``theta`` (no cache).

        Raises:
            DivergenceError: The filter diverged.
        """
        return replay(
            log.log,
            self.filter_name,
            self.strategy,
            self.tuning_for(log, theta),
            init=self.init,
            strategy_options=self.strategy_options,
            backend=self.backend,
        )

    @property
    def context(self) -> PointContext:
        """What :func:`evaluate_points` needs besides the points."""
        return PointContext(
            self.scored_logs,
            self.filter_name,
            self.strategy,
            self.names,
            self.init,
            self.strategy_options,
            self.backend,
        )

    def _score(self, points: list[FloatArray]) -> list[PointValue]:
        if self.pool is None or len(points) < 2:
            return evaluate_points(self.context, points)
        n_chunks = min(self.pool.n_workers, len(points))
        if self.backend in ("fast", "auto"):
            # two points or more per chunk: a chunk's points are batched as the local pass batches them
            n_chunks = max(min(n_chunks, len(points) // 2), 1)
        chunks = [points[k::n_chunks] for k in range(n_chunks)]
        scored = self.pool.map(evaluate_points, self.context, chunks)
        out: list[PointValue] = [PointValue(math.nan, "", 0.0)] * len(points)
        for k, values in enumerate(scored):
            out[k::n_chunks] = values
        return out

    def evaluate_many(self, thetas: Sequence[FloatArray]) -> list[float]:
        """``−Σ_logs log L`` at each of the log-parameter vectors ``thetas`` (each shape (n,)).

        The points not in the cache are scored together (one batched pass, or spread over the
        pool) and appended to ``evaluations.csv`` in the order given.
        """
        points = [np.asarray(t, dtype=np.float64) for t in thetas]
        todo: dict[tuple[float, ...], FloatArray] = {}
        for theta in points:
            key = _key(theta)
            if key not in self.cache and key not in todo:
                todo[key] = theta
        if todo:
            for (key, theta), value in zip(todo.items(), self._score(list(todo.values())), strict=True):
                self._record(key, theta, value)
        return [self.cache[_key(theta)] for theta in points]

    def _record(self, key: tuple[float, ...], theta: FloatArray, value: PointValue) -> None:
        self.cache[key] = value.neg_loglik
        self.replayed += 1
        self._append(
            {
                "eval": len(self.rows),
                **{f"log_{n}": repr(float(t)) for n, t in zip(self.names, theta, strict=True)},
                **{n: repr(math.exp(float(t))) for n, t in zip(self.names, theta, strict=True)},
                "neg_loglik": repr(value.neg_loglik),
                "wall_s": f"{value.wall_s:.3f}",
                "status": value.status,
            }
        )
        if self.on_eval is not None:
            self.on_eval(len(self.rows), value.neg_loglik)

    def __call__(self, theta: FloatArray) -> float:
        """``−log L`` summed over the logs at the log-parameters ``theta``, shape (n,)."""
        return self.evaluate_many([theta])[0]
