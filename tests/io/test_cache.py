"""The load cache: a second load of the same bag is served from Parquet, and stays correct."""

from __future__ import annotations

import os
from pathlib import Path

import pandas as pd
import pytest

from estwork.errors import DataWarning
from estwork.io import Log, load, save
from estwork.io import bag as bagio
from estwork.io.cache import cache_dir


def _forbid_decoding(monkeypatch: pytest.MonkeyPatch) -> None:
    def fail(*_a: object, **_k: object) -> None:
        msg = "the bag was decoded again"
        raise AssertionError(msg)

    monkeypatch.setattr(bagio, "read_topics", fail)


def test_second_load_comes_from_the_cache(
    flight: Log, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    bag = save(flight, tmp_path / "f.bag", format="ros1")
    first = load(bag)
    assert any(cache_dir().iterdir())
    _forbid_decoding(monkeypatch)
    second = load(bag)
    pd.testing.assert_frame_equal(first.imu, second.imu, check_exact=True)
    pd.testing.assert_frame_equal(first.pose, second.pose, check_exact=True)
    assert second.meta == first.meta


def test_no_cache_bypasses_it(flight: Log, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    bag = save(flight, tmp_path / "f.bag", format="ros1")
    load(bag)
    calls = []
    real = bagio.read_topics
    monkeypatch.setattr(bagio, "read_topics", lambda *a, **k: calls.append(1) or real(*a, **k))
    load(bag, cache=False)
    assert calls == [1]


def test_a_changed_file_or_other_options_miss_the_cache(flight: Log, tmp_path: Path) -> None:
    bag = save(flight, tmp_path / "f.bag", format="ros1")
    a = load(bag)
    b = load(bag, pose_time_offset_s=0.5)
    assert b.pose.index[0] == a.pose.index[0] + 500_000_000
    shorter = Log(flight.imu.iloc[:100], flight.pose.iloc[:10], None, flight.meta)
    save(shorter, bag, format="ros1", overwrite=True)
    os.utime(bag, ns=(1, 1))
    assert len(load(bag).imu) == 100


def test_cached_loads_repeat_their_warnings(flight: Log, tmp_path: Path) -> None:
    pose = flight.pose.copy()
    pose.iloc[0, pose.columns.get_loc("t_recv_ns")] = pose.index[0] - 1
    bag = save(Log(flight.imu, pose, None, flight.meta), tmp_path / "f.bag", format="ros1")
    for _ in range(2):
        with pytest.warns(DataWarning, match="arrive before their stamp"):
            load(bag)


def test_a_broken_cache_entry_is_a_miss(flight: Log, tmp_path: Path) -> None:
    bag = save(flight, tmp_path / "f.bag", format="ros1")
    load(bag)
    for entry in cache_dir().iterdir():
        (entry / "imu.parquet").write_bytes(b"garbage")
    assert len(load(bag).imu) == len(flight.imu)
