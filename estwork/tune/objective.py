"""The tuning objective: −log L of the replays of every log, with a cache and a log of evaluations.

Every evaluation appends one row to ``evaluations.csv`` (``eval``, the log-values
``log_<name>``, the values ``<name>``, ``neg_loglik``, ``wall_s``, ``status``) as soon as
it is done, so an interrupted tune loses at most the replay in progress: a new
:class:`Objective` on the same file reads the rows back into its cache, keyed by the
parameter vector, and the (deterministic) optimiser runs through them without
replaying.  A replay that diverges scores :data:`DIVERGED_PENALTY`.
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from estwork.eval.likelihood import innovation_loglik
from estwork.filters.tuning import Tuning
from estwork.io.log import Log
from estwork.oosm.base import StrategyOptions
from estwork.replay import DEFAULT_BACKEND, DivergenceError, Estimates, replay
from estwork.tune.params import apply_params
from estwork.typing import FloatArray

__all__ = ["DIVERGED_PENALTY", "Objective", "TuneLog"]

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
    ) -> None:
        self.logs = tuple(logs)
        self.filter_name = filter_name
        self.strategy = strategy
        self.names = tuple(names)
        self.init = init
        self.strategy_options = strategy_options
        self.backend = backend
        self.on_eval = on_eval
        self.path = evaluations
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
        with path.open(newline="") as fh:
            reader = csv.DictReader(fh)
            if reader.fieldnames != self.header:
                fh.close()
                path.unlink()  # another tune's file (other parameters): start over
                return
            for row in reader:
                try:
                    theta = np.array([float(row[f"log_{n}"]) for n in self.names])
                    value = float(row["neg_loglik"])
                except (KeyError, ValueError):
                    continue  # a row cut short by the interruption
                self.cache[_key(theta)] = value
                self.rows.append(row)
        self.resumed = len(self.cache)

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

    def __call__(self, theta: FloatArray) -> float:
        """``−log L`` summed over the logs at the log-parameters ``theta``, shape (n,)."""
        theta = np.asarray(theta, dtype=np.float64)
        key = _key(theta)
        if key in self.cache:
            return self.cache[key]
        start = time.perf_counter()
        total, status = 0.0, "ok"
        for log in self.logs:
            try:
                value = -innovation_loglik(self.run(log, theta).innovations)
            except DivergenceError:
                value, status = DIVERGED_PENALTY, "diverged"
            if not math.isfinite(value):
                value, status = DIVERGED_PENALTY, "not finite"
            total += value
        total = min(total, DIVERGED_PENALTY)
        wall_s = time.perf_counter() - start
        self.cache[key] = total
        self.replayed += 1
        self._append(
            {
                "eval": len(self.rows),
                **{f"log_{n}": repr(float(t)) for n, t in zip(self.names, theta, strict=True)},
                **{n: repr(math.exp(float(t))) for n, t in zip(self.names, theta, strict=True)},
                "neg_loglik": repr(total),
                "wall_s": f"{wall_s:.3f}",
                "status": status,
            }
        )
        if self.on_eval is not None:
            self.on_eval(len(self.rows), total)
        return total
