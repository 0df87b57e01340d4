"""Compare jobs that differ only in noise share one batched pass and give the results of single runs."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from estwork.compare import (
    CompareSpec,
    LogSource,
    ReplayOptions,
    parse_grid,
    plan_compare,
    run_compare,
    worker,
)
from estwork.compare.run import TIMING_COLUMNS
from estwork.fast import sweep

STDS = [0.005, 0.01, 0.02, 0.04]


def _spec(bag: Path, backend: str = "fast", strategies: tuple[str, ...] = ("naive",)) -> CompareSpec:
    grid = parse_grid({"measurement": {"position_std_m": STDS}}, source="grid.toml")
    return CompareSpec(
        logs=(LogSource(bag),),
        filters=("ekf",),
        strategies=strategies,
        grid=grid,
        options=ReplayOptions(init="truth", backend=backend),
    )


def _comparable(table: pd.DataFrame) -> pd.DataFrame:
    return table.drop(columns=[c for c in TIMING_COLUMNS if c in table.columns])


def _value(v: object) -> object:
    """A results cell; per-axis values are stored as JSON lists."""
    return json.loads(v) if isinstance(v, str) and v.startswith("[") else v


def test_noise_only_jobs_share_one_batched_pass_with_the_results_of_single_runs(
    short_bag: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls: list[int] = []
    real = sweep.replay_batch

    def counted(*args: Any, **kwargs: Any) -> Any:
        calls.append(len(args[3]))
        return real(*args, **kwargs)

    monkeypatch.setattr(sweep, "replay_batch", counted)
    batched = run_compare(_spec(short_bag), tmp_path / "batched")
    assert calls == [len(STDS)]
    assert len(batched.ran) == len(STDS) and not batched.failed
    monkeypatch.setattr(worker, "MAX_GROUP", 1)  # every job alone: the single fast replay
    alone = run_compare(_spec(short_bag), tmp_path / "alone")
    assert calls == [len(STDS)]
    a, b = _comparable(batched.results), _comparable(alone.results)
    assert list(a.columns) == list(b.columns) and len(a) == len(STDS)
    for column in a.columns:
        left, right = ([_value(v) for v in t[column]] for t in (a, b))
        try:
            np.testing.assert_allclose(
                np.asarray(left, dtype=np.float64), np.asarray(right, dtype=np.float64), rtol=1e-9, atol=1e-12
            )
        except (TypeError, ValueError):  # text columns (log, filter, oosm, job id)
            assert left == right, column
    assert a["position_rmse_m"].nunique() == len(STDS)
    resumed = run_compare(_spec(short_bag), tmp_path / "batched")
    assert not resumed.ran and len(resumed.skipped) == len(STDS)


def test_only_jobs_a_batched_kernel_runs_exactly_are_grouped(short_bag: Path) -> None:
    def groups(spec: CompareSpec) -> list[list[str]]:
        jobs = plan_compare(spec)
        return [[j.strategy for j in g] for g in worker.group_jobs(jobs)]

    assert sorted(groups(_spec(short_bag, strategies=("naive", "reprocess")))) == [
        ["naive"] * len(STDS),
        ["reprocess"] * len(STDS),
    ]
    assert all(len(g) == 1 for g in groups(replace(_spec(short_bag), filters=("eskf",))))
    assert all(len(g) == 1 for g in groups(_spec(short_bag, backend="filterpy")))
    other = replace(
        _spec(short_bag), logs=(LogSource(short_bag), LogSource(short_bag, pose_time_offset_s=0.01))
    )
    assert sorted(len(g) for g in groups(other)) == [len(STDS), len(STDS)]
