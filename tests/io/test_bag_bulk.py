"""ROS 1 bags written with records made in bulk are rosbags' per-message bags, byte for byte."""

from __future__ import annotations

import functools
from dataclasses import replace
from pathlib import Path

import pytest

from estwork.io import bag_write, save
from estwork.sim import load_scenario
from estwork.sim.simulate import simulate

CASES = [("two_sensors", 40.0, False), ("t3_3_gust", 6.0, True)]


@pytest.mark.parametrize(("name", "duration_s", "compress"), CASES)
def test_bulk_records_give_the_per_message_bag(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, name: str, duration_s: float, compress: bool
) -> None:
    """Several chunks (40 s is about 10 MB), extra pose sensors and extrinsics, bz2 chunks."""
    log = simulate(replace(load_scenario(name), duration_s=duration_s)).log
    bulk = save(log, tmp_path / "bulk.bag", format="ros1", compress=compress)
    monkeypatch.setattr(bag_write, "_write_streams", functools.partial(bag_write._write_streams, bulk=False))
    single = save(log, tmp_path / "single.bag", format="ros1", compress=compress)
    data = bulk.read_bytes()
    assert data.count(b"op=\x05") > (3 if not compress else 0)  # chunk records
    assert data == single.read_bytes()
