"""Stamps in another unit than the format's: one line that says so, not a rate no IMU has."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from estwork.io import save
from estwork.sim.kinematic import SyntheticSpec, synthetic_log
from tests.bad_input.conftest import assert_one_error


@pytest.fixture(scope="module")
def euroc(tmp_path_factory: pytest.TempPathFactory) -> Path:
    log = synthetic_log(SyntheticSpec(duration_s=2.0), seed=6)
    return save(log, tmp_path_factory.mktemp("units") / "euroc", format="euroc")


def _rewrite_imu_stamps(src: Path, dst: Path, stamps: object) -> Path:
    import shutil

    shutil.copytree(src, dst)
    csv = dst / "mav0" / "imu0" / "data.csv"
    table = pd.read_csv(csv, dtype=str)
    table.iloc[:, 0] = stamps(table.iloc[:, 0].astype(np.int64))  # type: ignore[operator]
    table.to_csv(csv, index=False)
    return dst


@pytest.mark.parametrize(("unit", "divisor"), [("µs", 1_000), ("ms", 1_000_000)])
def test_an_imu_stamped_in_micro_or_milliseconds_is_one_error(  # type: ignore[no-untyped-def]
    cli, euroc: Path, tmp_path: Path, unit: str, divisor: int
) -> None:
    folder = _rewrite_imu_stamps(euroc, tmp_path / unit, lambda t: (t // divisor).astype(str))
    for command in ("info", "replay"):
        args = [command, str(folder)] + (
            ["--filter", "eskf", "-o", str(tmp_path / "r")] if command == "replay" else []
        )
        result = cli(*args)
        assert_one_error(result, 1, "imu0", "no IMU has", "Hz", "ns")
    assert not (tmp_path / "r").exists()


def test_nanosecond_stamps_written_as_seconds_are_one_error(cli, euroc: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    folder = _rewrite_imu_stamps(
        euroc, tmp_path / "seconds", lambda t: [f"{v // 10**9}.{v % 10**9:09d}" for v in t.tolist()]
    )
    result = cli("info", str(folder))
    line = assert_one_error(result, 1, "data.csv", "fraction of a nanosecond", "integer nanoseconds")
    assert "seconds" in line
