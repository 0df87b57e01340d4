"""Every numeric option is refused where it is parsed: exit 2, the option and the value named."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.bad_input.conftest import assert_one_error
from tests.conftest import sha256_tree

BAD_OFFSETS = ["nan", "inf", "-inf", "1e10", "-1e7", "abc", ""]
BAD_HORIZONS = ["nan", "inf", "0", "-1", "1e9", "x"]
BAD_TOLERANCES = ["nan", "-inf", "-0.5", "1e6"]
BAD_VECTORS = ["nan,0,0", "0,inf,0", "0,0,-inf", "1,2", "1,2,3,4", "a,b,c", "1e9,0,0", ""]
BAD_DURATIONS = ["nan", "inf", "-inf", "0", "-1", "1e-9", "1e7", "1e9", "x"]
BAD_SEEDS = ["-1", "1.5", "x", str(2**64), "nan"]


@pytest.mark.parametrize("value", BAD_OFFSETS)
@pytest.mark.parametrize("command", ["info", "replay"])
def test_pose_time_offset_is_finite_and_bounded(
    cli, tiny_bag: Path, tmp_path: Path, command: str, value: str
) -> None:  # type: ignore[no-untyped-def]
    before = sha256_tree(tiny_bag)
    extra = ["--filter", "ekf", "-o", str(tmp_path / "run")] if command == "replay" else []
    result = cli(command, str(tiny_bag), *extra, f"--pose-time-offset={value}")
    assert_one_error(result, 2, "--pose-time-offset", repr(value))
    assert sha256_tree(tiny_bag) == before
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("value", BAD_HORIZONS)
def test_horizon_is_positive_finite_seconds(cli, tiny_bag: Path, tmp_path: Path, value: str) -> None:  # type: ignore[no-untyped-def]
    result = cli("replay", str(tiny_bag), "--filter", "ekf", "-o", str(tmp_path / "r"), f"--horizon={value}")
    assert_one_error(result, 2, "--horizon", repr(value))


@pytest.mark.parametrize("value", BAD_TOLERANCES)
def test_drop_tolerance_is_finite_seconds(cli, tiny_bag: Path, tmp_path: Path, value: str) -> None:  # type: ignore[no-untyped-def]
    result = cli(
        "replay",
        str(tiny_bag),
        "--filter",
        "ekf",
        "--oosm",
        "drop",
        "-o",
        str(tmp_path / "r"),
        f"--drop-tolerance={value}",
    )
    assert_one_error(result, 2, "--drop-tolerance", repr(value))


@pytest.mark.parametrize("value", BAD_VECTORS)
def test_lever_arm_is_three_finite_metres(cli, tiny_bag: Path, tmp_path: Path, value: str) -> None:  # type: ignore[no-untyped-def]
    result = cli(
        "replay", str(tiny_bag), "--filter", "ekf", "-o", str(tmp_path / "r"), f"--lever-arm={value}"
    )
    assert_one_error(result, 2, "--lever-arm")


@pytest.mark.parametrize("value", BAD_DURATIONS)
def test_sample_duration_is_bounded(cli, tmp_path: Path, value: str) -> None:  # type: ignore[no-untyped-def]
    result = cli("sample", str(tmp_path / "s.bag"), f"--duration={value}")
    assert_one_error(result, 2, "--duration", repr(value))
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("value", BAD_SEEDS)
def test_sample_seed_is_a_non_negative_integer(cli, tmp_path: Path, value: str) -> None:  # type: ignore[no-untyped-def]
    result = cli("sample", str(tmp_path / "s.bag"), f"--seed={value}")
    assert_one_error(result, 2, "--seed", repr(value))


@pytest.mark.parametrize("value", ["nan", "inf", "0", "1e7", "1e-9", "-3"])
def test_simulate_duration_is_bounded(cli, tmp_path: Path, value: str) -> None:  # type: ignore[no-untyped-def]
    result = cli("simulate", "t3_1_hover", "-o", str(tmp_path / "s.bag"), f"--duration={value}")
    assert_one_error(result, 2, "--duration", repr(value))
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("value", ["-2", "x"])
def test_simulate_seed_is_a_non_negative_integer(cli, tmp_path: Path, value: str) -> None:  # type: ignore[no-untyped-def]
    result = cli("simulate", "t3_1_hover", "-o", str(tmp_path / "s.bag"), f"--seed={value}")
    assert_one_error(result, 2, "--seed", repr(value))


def test_library_load_refuses_a_non_finite_offset(tiny_bag: Path) -> None:
    from estwork.errors import DataError
    from estwork.io import load

    with pytest.raises(DataError, match="pose time offset nan"):
        load(tiny_bag, pose_time_offset_s=float("nan"))
