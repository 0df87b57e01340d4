"""The load cache: a second load of the same bag is served from Parquet, and stays correct."""

from __future__ import annotations

import math
import os
from dataclasses import astuple, replace
from pathlib import Path

import pandas as pd
import pytest

from estwork.errors import DataWarning
from estwork.io import Inventory, Log, inventory, load, save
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


def _fields(inv: Inventory) -> list[tuple[object, ...]]:
    """The streams of an inventory field by field, NaN spelled "nan" so that it compares equal."""
    return [
        tuple("nan" if isinstance(v, float) and math.isnan(v) else v for v in astuple(s)) for s in inv.streams
    ]


def test_a_second_inventory_of_a_bag_comes_from_the_cache_and_is_the_same(
    flight: Log, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    bag = save(flight, tmp_path / "f.bag", format="ros1")
    first = inventory(bag)
    _forbid_decoding(monkeypatch)
    second = inventory(bag)
    assert _fields(second) == _fields(first)
    assert (second.path, second.format, second.notes) == (first.path, first.format, first.notes)
    with pytest.raises(AssertionError, match="decoded again"):
        inventory(bag, cache=False)


def test_an_inventory_is_recomputed_when_the_bag_changes(flight: Log, tmp_path: Path) -> None:
    bag = save(flight, tmp_path / "f.bag", format="ros1")
    first = inventory(bag)
    shorter = replace(flight, imu=flight.imu.iloc[:50])
    save(shorter, bag, format="ros1", overwrite=True)
    counts = {s.name: s.count for s in inventory(bag).streams}
    assert counts["/imu"] == 50 != {s.name: s.count for s in first.streams}["/imu"]
