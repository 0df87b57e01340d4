"""Truth topics of a bag: a world-frame velocity topic replaces the rotated twist."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import estwork
from estwork.errors import DataWarning
from estwork.io import Log, save
from estwork.io import bag as bagio

ODOM = "/ground_truth/odometry"
SIDE = {"velocity": f"{ODOM}/velocity", "accel": f"{ODOM}/bias_accel", "gyro": f"{ODOM}/bias_gyro"}


def _topics(flight: Log, tmp_path: Path) -> dict[str, bagio.TopicData]:
    bag = save(flight, tmp_path / "f.bag", format="ros1")
    with bagio.open_bag(bag, ros1=True) as source:
        return bagio.read_topics(source, [ODOM, *SIDE.values()])


def test_a_world_velocity_topic_is_the_truth_velocity(flight: Log, tmp_path: Path) -> None:
    data = _topics(flight, tmp_path)
    truth = bagio.to_truth_frame(data[ODOM], "f.bag", {k: data[t] for k, t in SIDE.items()})
    twist = bagio.to_truth_frame(data[ODOM], "f.bag")  # the odometry alone: its twist rotated
    assert flight.truth is not None
    for c in ("vx", "vy", "vz", "bax", "bgz"):
        np.testing.assert_array_equal(truth[c].to_numpy(), flight.truth[c].to_numpy())
    assert list(truth.columns) == [*twist.columns, "bax", "bay", "baz", "bgx", "bgy", "bgz"]
    np.testing.assert_array_equal(
        truth[list(twist.columns.drop(["vx", "vy", "vz"]))], twist.drop(columns=["vx", "vy", "vz"])
    )
    # the rotated twist agrees with the world velocity the simulation wrote
    np.testing.assert_allclose(twist[["vx", "vy", "vz"]], truth[["vx", "vy", "vz"]], rtol=0, atol=1e-9)


def test_a_velocity_topic_on_other_stamps_is_warned_about_and_the_twist_used(
    flight: Log, tmp_path: Path
) -> None:
    data = _topics(flight, tmp_path)
    vel = data[SIDE["velocity"]]
    shifted = dataclasses.replace(vel, decoded=dataclasses.replace(vel.decoded, t_ns=vel.decoded.t_ns + 1))
    biases = {"velocity": shifted, "accel": data[SIDE["accel"]], "gyro": data[SIDE["gyro"]]}
    with pytest.warns(DataWarning, match="does not share the stamps"):
        truth = bagio.to_truth_frame(data[ODOM], "f.bag", biases)
    twist = bagio.to_truth_frame(data[ODOM], "f.bag")
    np.testing.assert_array_equal(truth[["vx", "vy", "vz"]], twist[["vx", "vy", "vz"]])
    assert "bax" in truth.columns and "bgz" in truth.columns


def test_loading_a_bag_with_a_world_velocity_topic_imports_no_scipy(flight: Log, tmp_path: Path) -> None:
    bag = save(flight, tmp_path / "f.bag", format="ros1")
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(Path(estwork.__file__).resolve().parents[1]), env.get("PYTHONPATH", "")]
    )
    code = f"import sys\nfrom estwork.io import load\nload({str(bag)!r}, cache=False)\n"
    code += "print('scipy' in sys.modules)"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
    assert proc.stdout.strip() == "False"
