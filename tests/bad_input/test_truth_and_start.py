"""A truth that cannot score the log, and a start state that is no state: one line, or a warning."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from estwork.errors import DataWarning
from estwork.io import load, save
from estwork.sim.kinematic import SyntheticSpec, synthetic_log
from tests.bad_input.conftest import assert_one_error


def _tum(path: Path, t_s: np.ndarray, p: np.ndarray) -> Path:
    rows = [f"{t:.9f} {x:.6f} {y:.6f} {z:.6f} 0 0 0 1" for t, (x, y, z) in zip(t_s, p, strict=True)]
    path.write_text("# t x y z qx qy qz qw\n" + "\n".join(rows) + "\n")
    return path


def _bag_without_truth(tmp_path: Path, duration_s: float, seed: int) -> tuple[Path, np.ndarray, np.ndarray]:
    """A flight saved without its truth, and the truth's stamps [s] and positions [m] for a TUM file."""
    log = synthetic_log(SyntheticSpec(duration_s=duration_s), seed=seed)
    bag = save(dataclasses.replace(log, truth=None), tmp_path / "f.bag", format="ros1")
    assert log.truth is not None
    return bag, log.truth.index.to_numpy() * 1e-9, log.truth[["px", "py", "pz"]].to_numpy()


def test_a_truth_of_one_sample_is_one_error(cli, tiny_bag: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    t0 = int(load(tiny_bag).imu.index[0]) * 1e-9
    truth = _tum(tmp_path / "one.txt", np.array([t0 + 0.5]), np.array([[0.0, 0.0, 1.0]]))
    result = cli(
        "replay", str(tiny_bag), "--filter", "eskf", "--truth", str(truth), "-o", str(tmp_path / "r")
    )
    assert_one_error(result, 1, "one.txt", "one sample", "two or more")
    assert not (tmp_path / "r").exists()


def test_a_truth_of_another_trajectory_or_half_the_span_is_warned_about(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    bag, t_s, p = _bag_without_truth(tmp_path, 6.0, seed=4)
    own = _tum(tmp_path / "own.txt", t_s, p)
    result = cli("info", str(bag), "--truth", str(own))
    assert result.code == 0 and result.warnings == [], result.err
    moved = _tum(tmp_path / "moved.txt", t_s, p + np.array([2.0, 0.0, 0.0]))  # another flight's
    result = cli("info", str(bag), "--truth", str(moved))
    assert result.code == 0 and any("median 2.0" in w and "moved.txt" in w for w in result.warnings), (
        result.err
    )
    lever_log = synthetic_log(SyntheticSpec(duration_s=3.0, p_bs_m=(0.0, 0.0, 0.8)), seed=4)
    lever = save(lever_log, tmp_path / "l.bag", format="ros1")
    result = cli("info", str(lever))  # its own truth, a sensor 0.8 m from the body origin: no doubt
    assert result.code == 0 and result.warnings == [], result.err
    late = _tum(tmp_path / "late.txt", t_s + 4.5, p)  # on another clock: a quarter overlaps
    result = cli("info", str(bag), "--truth", str(late))
    assert result.code == 0 and any("covers 25 %" in w and "late.txt" in w for w in result.warnings), (
        result.err
    )


def test_a_start_quaternion_that_is_no_rotation_is_one_error(cli, tiny_bag: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    for name, q in (("zero", "0,0,0,0"), ("long", "0,0,0,2")):
        config = tmp_path / f"{name}.toml"
        config.write_text(f"[initial]\nx0 = [0,0,1, 0,0,0, {q}, 0,0,0, 0,0,0]\n")
        for command in (("replay",), ("calibrate",)):
            out = tmp_path / f"{name}-{command[0]}"
            result = cli(*command, str(tiny_bag), "--filter", "eskf", "--config", str(config), "-o", str(out))
            assert_one_error(result, 1, "x0", "unit quaternion", "norm")
            assert not out.exists()


def test_a_tum_truth_with_a_row_written_twice_loads_as_without_it(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    bag, t_s, p = _bag_without_truth(tmp_path, 3.0, seed=5)
    once = _tum(tmp_path / "once.txt", t_s, p)
    lines = (tmp_path / "once.txt").read_text().splitlines()
    twice = tmp_path / "twice.txt"
    twice.write_text("\n".join([*lines[:60], lines[59], *lines[60:]]) + "\n")
    result = cli("info", str(bag), "--truth", str(twice))
    assert result.code == 0 and any("exact duplicate truth" in w for w in result.warnings), result.err
    a = load(bag, truth=str(once)).truth
    with pytest.warns(DataWarning, match="exact duplicate"):
        b = load(bag, truth=str(twice)).truth
    assert a is not None and b is not None
    np.testing.assert_array_equal(a.index.to_numpy(), b.index.to_numpy())
    np.testing.assert_allclose(b[["vx", "vy", "vz"]].to_numpy(), a[["vx", "vy", "vz"]].to_numpy(), atol=0)
