"""Shared fixtures: synthetic logs written into tmp_path, and the real data when present."""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from hypothesis import settings

from estwork.io import Log, save
from estwork.sim.kinematic import SyntheticSpec, synthetic_log

SHARED_REAL = Path(__file__).resolve().parents[2] / "shared" / "real"

# Property tests assert behaviour, not speed: on a shared 2-core machine a first call that imports
# SciPy can take half a second, which Hypothesis's per-example deadline would report as a failure.
settings.register_profile("estwork", deadline=None)
settings.load_profile("estwork")


@pytest.fixture(autouse=True)
def _private_cache(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> None:
    """Every test gets its own load cache."""
    monkeypatch.setenv("ESTWORK_CACHE_DIR", str(tmp_path_factory.mktemp("cache")))


@pytest.fixture
def real() -> Path:
    """``../shared/real``; tests using it skip cleanly when it is absent."""
    if not SHARED_REAL.is_dir():
        pytest.skip("../shared/real is not available")
    return SHARED_REAL


@pytest.fixture(scope="session")
def flight() -> Log:
    """A 10 s synthetic flight: IMU with orientation, delayed pose, truth with biases."""
    return synthetic_log(SyntheticSpec(duration_s=10.0), seed=1)


def sha256_tree(path: Path) -> str:
    """Hash of a file or of every file under a folder (to prove inputs are unmodified)."""
    h = hashlib.sha256()
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    for f in files:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def exploding_filter() -> object:
    """A user filter (through the adapter) whose state grows a thousandfold per step."""
    import numpy as np
    from filterpy.kalman import ExtendedKalmanFilter

    from estwork.filters.adapter import FilterpyAdapter

    F = np.eye(6) * 1e3
    return FilterpyAdapter(
        ExtendedKalmanFilter(dim_x=6, dim_z=3),
        names=("px", "py", "pz", "vx", "vy", "vz"),
        name="exploder",
        fx=lambda x, imu, dt: F @ x,
        F=lambda x, imu, dt: F,
        Q=lambda dt: np.eye(6) * 1e-6,
        hx=lambda x, z: x[:3],
        H=lambda x, z: np.hstack([np.eye(3), np.zeros((3, 3))]),
        R=lambda z: np.eye(3),
    )


ARRIVAL_PERIODS_MS = (50, 50, 47, 53)
"""Periods [ms] of an arrival-stamped 20 Hz stream, repeated: median 50 ms, spread √4.5 ms."""


def period_stamps(periods_ms: list[int], t0_ns: int = 1_700_000_000_000_000_000) -> np.ndarray:
    """Stamps [ns] from ``t0_ns`` with the given periods [ms], shape (len(periods_ms) + 1,)."""
    return t0_ns + np.concatenate([[0], np.cumsum(np.asarray(periods_ms, np.int64) * 1_000_000)])


def leica_folder(flight: Log, path: Path, periods_ms: list[int], comment: str | None) -> Path:
    """A EuRoC folder at ``path``: ``flight``'s IMU and truth, and its positions as a ``leica0``
    stream stamped at ``periods_ms`` (arriving 10 ms late), whose ``sensor.yaml`` carries
    ``comment`` (none when None)."""
    t_ns = period_stamps(periods_ms, int(flight.pose.index[0]))
    rows = flight.pose.iloc[: len(t_ns)]
    pose = pd.DataFrame(
        {"t_recv_ns": t_ns + 10_000_000, **{c: rows[c].to_numpy() for c in ("px", "py", "pz")}},
        index=pd.Index(t_ns, name="t_ns"),
    )
    folder = save(Log(flight.imu, pose, flight.truth, flight.meta), path, format="euroc")
    yaml = folder / "mav0" / "leica0" / "sensor.yaml"
    if comment is not None:
        yaml.write_text(f"comment: {comment}\n" + yaml.read_text())
    return folder


def completed_on(cluster: Any, prefix: str) -> int:
    """Tasks keyed ``prefix…`` that an in-process Dask cluster's scheduler saw finish (``processes=False``).

    The scheduler keeps every key prefix's transition counts after its tasks are forgotten, so
    this tells work done on the cluster from work done here.
    """
    task_prefix = cluster.scheduler.task_prefixes.get(prefix)
    return 0 if task_prefix is None else int(task_prefix.state_counts["memory"])
