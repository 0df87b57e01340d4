"""``estwork sample``: the kinematic flight written to a log, with the simulator's sensor values."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from estwork.cli import main
from estwork.io import load
from estwork.sim.kinematic import SyntheticSpec, synthetic_log
from estwork.sim.params import ImuParams, PoseSensorParams


def test_sample_writes_imu_delayed_poses_and_truth(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "flight.bag"
    assert main(["sample", str(out), "--duration", "2", "--seed", "4"]) == 0
    assert "400 IMU samples at 200 Hz, 40 poses at 20 Hz arriving 0.1 s late" in capsys.readouterr().out
    log = load(out, cache=False)
    assert len(log.imu) == 400
    assert len(log.pose) == 40
    assert log.truth is not None
    delay_ns = (log.pose["t_recv_ns"] - log.pose.index.to_numpy()).to_numpy()
    np.testing.assert_array_equal(delay_ns, 100_000_000)
    np.testing.assert_allclose(log.meta.p_bs, PoseSensorParams().p_bs_m)


def test_sample_is_the_kinematic_flight_of_the_same_seed(tmp_path: Path) -> None:
    out = tmp_path / "flight"
    assert main(["sample", str(out), "--format", "parquet", "--duration", "1", "--seed", "7"]) == 0
    written = load(out, cache=False)
    made = synthetic_log(SyntheticSpec(duration_s=1.0), seed=7)
    np.testing.assert_allclose(
        written.imu[["wx", "ay"]].to_numpy(), made.imu[["wx", "ay"]].to_numpy(), atol=1e-12
    )


def test_the_kinematic_flight_takes_its_sensor_values_from_the_simulator() -> None:
    spec, imu, pose = SyntheticSpec(), ImuParams(), PoseSensorParams()
    assert spec.accel_bias_mps2 == imu.accel_offset_mps2
    assert spec.gyro_bias_radps == imu.gyro_offset_radps
    assert spec.accel_noise_std_mps2 == imu.accel_noise_std_mps2
    assert spec.gyro_noise_std_radps == imu.gyro_noise_std_radps
    assert spec.pose_noise_std_m == pose.position_std_m
    assert spec.pose_noise_std_rad == pose.orientation_std_rad
    assert spec.p_bs_m == pose.p_bs_m
    assert spec.pose_delay_s == pose.delay_s
