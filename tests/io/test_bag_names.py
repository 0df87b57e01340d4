"""A ROS 2 bag folder named ``*.bag`` reads back: the format comes from the content, not the name."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest

from estwork.io import Log, load, save
from tests.conftest import sha256_tree


@pytest.mark.parametrize("fmt", ["ros2", "mcap"])
def test_a_ros2_bag_folder_named_like_a_ros1_bag_reads_back(flight: Log, tmp_path: Path, fmt: str) -> None:
    path = save(flight, tmp_path / "flight.bag", format=fmt)
    assert path.is_dir()
    before = sha256_tree(path)
    leftovers = set(Path(tempfile.gettempdir()).glob("estwork-bag-*"))
    log = load(path, cache=False)
    assert sha256_tree(path) == before  # read in place, nothing added
    assert set(Path(tempfile.gettempdir()).glob("estwork-bag-*")) == leftovers  # its link removed
    np.testing.assert_array_equal(log.imu.index.to_numpy(), flight.imu.index.to_numpy())
    np.testing.assert_array_equal(
        log.imu[["ax", "ay", "az"]].to_numpy(), flight.imu[["ax", "ay", "az"]].to_numpy()
    )
