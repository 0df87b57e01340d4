"""PX4 ULog, HDF5 and named-column CSV logs."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from estwork.io import inventory, load
from estwork.io.formats import detect_format


def test_hdf5_imu_and_truth(tmp_path: Path) -> None:
    path = tmp_path / "data.hdf5"
    ts = 1525745865.0 + np.arange(50) * 0.01
    rng = np.random.default_rng(3)
    gyro, accel = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    q = Rotation.random(50, random_state=4).as_quat()
    pos = np.column_stack([np.arange(50) * 0.02, np.zeros(50), np.ones(50)])
    with h5py.File(path, "w") as f:
        f["ts"], f["gyro_raw"], f["accel_raw"] = ts, gyro, accel
        f["traj_target"] = np.column_stack([pos, q])
    assert detect_format(path) == "hdf5"
    log = load(path)
    np.testing.assert_array_equal(log.imu.index.to_numpy(), np.round(ts * 1e9).astype(np.int64))
    np.testing.assert_array_equal(log.imu[["wx", "wy", "wz"]].to_numpy(), gyro)
    np.testing.assert_array_equal(log.imu[["ax", "ay", "az"]].to_numpy(), accel)
    assert log.truth is not None
    # 0.02 m per 10 ms; float-second stamps jitter by ~0.1 µs, hence the tolerance
    np.testing.assert_allclose(log.truth["vx"].to_numpy(), 2.0, rtol=1e-4)


def test_hdf5_without_the_datasets_is_a_clear_error(tmp_path: Path) -> None:
    from estwork.errors import DataError

    path = tmp_path / "other.h5"
    with h5py.File(path, "w") as f:
        f["temperature"] = np.zeros(3)
    with pytest.raises(DataError, match=r"lacks the datasets ts, gyro_raw and accel_raw.*'temperature'"):
        load(path)


def test_xsens_style_csv_converts_degrees_and_euler_angles(tmp_path: Path) -> None:
    path = tmp_path / "IMU_1.csv"
    path.write_text(
        "time,Euler_X,Euler_Y,Euler_Z,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z\n"
        "0,0,0,90,0,0,9.81,180,0,0\n"
        "0.008333,10,-20,30,0,0,9.81,0,-90,0\n"
    )
    log = load(path)
    assert list(log.imu.index) == [0, 8_333_000]
    np.testing.assert_allclose(log.imu["wx"].iloc[0], np.pi)
    np.testing.assert_allclose(log.imu["wy"].iloc[1], -np.pi / 2)
    q0 = log.imu[["qx", "qy", "qz", "qw"]].to_numpy()[0]
    np.testing.assert_allclose(q0, [0, 0, np.sin(np.pi / 4), np.cos(np.pi / 4)], atol=1e-12)
    # roll 10, pitch -20, yaw 30 deg: R = Rz(yaw) Ry(pitch) Rx(roll)
    r, p, y = np.deg2rad([10.0, -20.0, 30.0])
    rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    q1 = log.imu[["qx", "qy", "qz", "qw"]].to_numpy()[1]
    np.testing.assert_allclose(Rotation.from_quat(q1).as_matrix(), rz @ ry @ rx, atol=1e-12)


def test_ned_position_csv_becomes_z_up(tmp_path: Path) -> None:
    path = tmp_path / "GT.csv"
    path.write_text("time,speed(m/s),North,East,Down\n0,1,1.0,2.0,-3.0\n0.1,1,1.5,2.5,-3.5\n")
    log = load(path)
    np.testing.assert_array_equal(log.pose[["px", "py", "pz"]].to_numpy(), [[2.0, 1.0, 3.0], [2.5, 1.5, 3.5]])
    assert not log.pose_has_orientation


@pytest.mark.real
def test_px4_ulog_imu_matches_pyulog(real: Path) -> None:
    from pyulog import ULog

    path = real / "px4_pyulog/test/sample.ulg"
    log = load(path)
    sc = next(d for d in ULog(str(path)).data_list if d.name == "sensor_combined")
    assert len(log.imu) == len(sc.data["timestamp"]) == 17070
    np.testing.assert_array_equal(log.imu.index.to_numpy(), sc.data["timestamp"].astype(np.int64) * 1000)
    np.testing.assert_array_equal(log.imu["wz"].to_numpy(), sc.data["gyro_rad[2]"].astype(np.float64))
    np.testing.assert_array_equal(
        log.imu["az"].to_numpy(), sc.data["accelerometer_m_s2[2]"].astype(np.float64)
    )
    inv = inventory(path)
    assert next(s for s in inv.streams if s.name == "sensor_combined").role == "imu"


@pytest.mark.real
def test_blackbird_hdf5_and_ansfl_csv_load(real: Path) -> None:
    bb = load(real / "blackbird_clover_yawForward_maxSpeed5p0/test/data.hdf5")
    assert len(bb.imu) == 3000 and bb.truth is not None
    # body z points down in Blackbird: hovering reads about -10 m/s² on z
    assert bb.imu["az"].median() < -8.0
    imu = load(real / "ansfl_quadrotor_mimu/Horizontal/path_4/IMU_1.csv")
    assert len(imu.imu) == 4801 and imu.has_orientation
    gt = load(real / "ansfl_quadrotor_mimu/Horizontal/path_4/GT.csv")
    assert len(gt.pose) == 401
