"""Decompressed ROS 1 chunks are kept per process, by content: a bag read twice is decompressed once."""

from __future__ import annotations

import bz2
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from estwork.io import Log, inventory, load, save
from estwork.io import ros1 as ros1_module
from estwork.io.ros1 import Ros1Bag, _ChunkMemo


@pytest.fixture
def counted_bz2(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """A fresh chunk memo, and the sizes of the chunks bz2 decompresses from now on."""
    monkeypatch.setattr(ros1_module, "_MEMO", _ChunkMemo(ros1_module.CHUNK_MEMO_BYTES))
    sizes: list[int] = []
    real = bz2.decompress

    def counting(data: bytes) -> bytes:
        sizes.append(len(data))
        return real(data)

    monkeypatch.setattr(bz2, "decompress", counting)
    return sizes


def test_info_decompresses_each_chunk_of_a_bag_once(
    flight: Log, tmp_path: Path, counted_bz2: list[int]
) -> None:
    bag = save(flight, tmp_path / "f.bag", format="ros1", compress=True)
    with Ros1Bag(bag) as b:
        n_chunks = len(b.chunks)
        assert {c.compression for c in b.chunks} == {"bz2"}
    inventory(bag, cache=False)
    log = load(bag, cache=False)
    assert len(counted_bz2) == n_chunks  # the stream list and the load share the chunks
    pd.testing.assert_frame_equal(log.imu, load(save(flight, tmp_path / "plain.bag", format="ros1")).imu)


def test_a_rewritten_bag_is_never_served_its_old_chunks(
    flight: Log, tmp_path: Path, counted_bz2: list[int]
) -> None:
    bag = save(flight, tmp_path / "f.bag", format="ros1", compress=True)
    first = load(bag, cache=False)
    imu = flight.imu.copy()
    imu["ax"] = imu["ax"] + 1.0  # same size, other bytes
    save(Log(imu, flight.pose, flight.truth, flight.meta), bag, format="ros1", compress=True, overwrite=True)
    second = load(bag, cache=False)
    np.testing.assert_allclose(
        second.imu["ax"].to_numpy(), first.imu["ax"].to_numpy() + 1.0, rtol=0, atol=1e-12
    )


def test_the_memo_drops_the_least_recently_used_chunks_beyond_its_size() -> None:
    memo = _ChunkMemo(max_bytes=10)
    a, b, c = (memo.key("bz2", s) for s in (b"a", b"b", b"c"))
    memo.put(a, b"1234")
    memo.put(b, b"5678")
    assert memo.get(a) == b"1234"  # a is now the most recently used
    memo.put(c, b"9012")
    assert memo.get(b) is None and memo.get(a) == b"1234" and memo.get(c) == b"9012"
    memo.put(memo.key("bz2", b"big"), b"x" * 11)  # larger than the memo: not kept
    assert memo.get(memo.key("bz2", b"big")) is None and memo.get(c) == b"9012"
