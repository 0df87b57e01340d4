"""Short logs for compares: a 4 s synthetic flight written as a ROS 1 bag."""

from __future__ import annotations

from pathlib import Path

import pytest

from estwork.compare import CompareSpec, LogSource, ReplayOptions, parse_grid
from estwork.io import save
from estwork.sim.kinematic import SyntheticSpec, synthetic_log


@pytest.fixture(scope="session")
def short_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 4 s synthetic flight (800 IMU samples, 80 poses 0.1 s late, truth)."""
    log = synthetic_log(SyntheticSpec(duration_s=4.0), seed=3)
    return save(log, tmp_path_factory.mktemp("logs") / "short.bag", format="ros1")


def small_spec(bag: Path) -> CompareSpec:
    """ekf × (naive, reprocess) × two pose noise values: four jobs of about a second each."""
    grid = parse_grid({"measurement": {"position_std_m": [0.01, 0.02]}}, source="grid.toml")
    return CompareSpec(
        logs=(LogSource(bag),),
        filters=("ekf",),
        strategies=("naive", "reprocess"),
        grid=grid,
        options=ReplayOptions(init="truth"),
    )
