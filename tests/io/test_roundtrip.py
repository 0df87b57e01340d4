"""Write then read gives back the identical Log, for every writer."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from estwork.io import Log, load, save
from estwork.io.tum import read_tum, write_tum, write_tum_columns

CASES = [
    ("ros1", "log.bag"),
    ("ros2", "log_sqlite"),
    ("mcap", "log_mcap"),
    ("mcap", "log.mcap"),
    ("euroc", "log_euroc"),
    ("parquet", "log_parquet"),
]


def assert_same_streams(a: Log, b: Log) -> None:
    pd.testing.assert_frame_equal(a.imu, b.imu, check_exact=True)
    pd.testing.assert_frame_equal(a.pose, b.pose, check_exact=True)
    assert (a.truth is None) == (b.truth is None)
    if a.truth is not None and b.truth is not None:
        pd.testing.assert_frame_equal(a.truth, b.truth, check_exact=True)


@pytest.mark.parametrize(("fmt", "name"), CASES, ids=[c[1] for c in CASES])
def test_write_then_read_gives_the_identical_log(flight: Log, tmp_path: Path, fmt: str, name: str) -> None:
    out = save(flight, tmp_path / name, format=fmt)
    back = load(out, cache=False)
    assert_same_streams(flight, back)
    assert back.imu.index.dtype == np.int64
    assert back.imu["t_recv_ns"].dtype == np.int64
    assert back.meta.sha256 and len(back.meta.sha256) == 64


@pytest.mark.parametrize(("fmt", "name"), CASES[:4], ids=[c[1] for c in CASES[:4]])
def test_bags_keep_topics_types_and_frame_ids(flight: Log, tmp_path: Path, fmt: str, name: str) -> None:
    back = load(save(flight, tmp_path / name, format=fmt), cache=False)
    assert (back.meta.imu_topic, back.meta.pose_topic, back.meta.truth_topic) == (
        "/imu",
        "/pose",
        "/ground_truth/odometry",
    )
    assert back.meta.msgtypes["/pose"] == "geometry_msgs/msg/PoseStamped"
    assert back.meta.frame_ids["imu"] == "imu"
    assert back.meta.frame_ids["truth_child"] == "body"
    assert back.meta.p_bs == flight.meta.p_bs  # the extrinsic travels as <pose>/extrinsic
    assert back.meta.q_bs == flight.meta.q_bs


@pytest.mark.parametrize(
    ("fmt", "name"), [("ros1", "c.bag"), ("mcap", "c_mcap"), ("mcap", "c.mcap"), ("ros2", "c_db")]
)
def test_compressed_bags_round_trip(flight: Log, tmp_path: Path, fmt: str, name: str) -> None:
    plain = save(flight, tmp_path / f"plain_{name}", format=fmt)
    packed = save(flight, tmp_path / name, format=fmt, compress=True)
    assert_same_streams(flight, load(packed, cache=False))

    def size(p):
        return sum(f.stat().st_size for f in p.rglob("*")) if p.is_dir() else p.stat().st_size

    assert size(packed) < 0.8 * size(plain)


def test_position_only_and_covariance_streams_round_trip(flight: Log, tmp_path: Path) -> None:
    pose = flight.pose[["t_recv_ns", "px", "py", "pz"]].copy()
    for c in ("var_px", "var_py", "var_pz"):
        pose[c] = 1e-4
    leica = Log(flight.imu, pose, None, flight.meta)
    full = flight.pose.copy()
    for c in ("var_px", "var_py", "var_pz", "var_rx", "var_ry", "var_rz"):
        full[c] = np.linspace(1e-4, 2e-4, len(full))
    vicon = Log(flight.imu, full, None, flight.meta)
    for fmt, name in (("ros1", "a.bag"), ("mcap", "b.mcap"), ("euroc", "c"), ("parquet", "d")):
        for i, log in enumerate((leica, vicon)):
            back = load(save(log, tmp_path / f"{i}{name}", format=fmt), cache=False)
            if fmt in ("ros1", "mcap") and log is leica:
                # PointStamped carries no covariance: the variances are not kept in bags
                pd.testing.assert_frame_equal(
                    back.pose, pose[["t_recv_ns", "px", "py", "pz"]], check_exact=True
                )
            else:
                pd.testing.assert_frame_equal(back.pose, log.pose, check_exact=True)


def test_imu_without_orientation_round_trips_through_rep145(flight: Log, tmp_path: Path) -> None:
    imu = flight.imu.drop(columns=["qx", "qy", "qz", "qw"])
    log = Log(imu, flight.pose, None, flight.meta)
    for fmt, name in (("ros1", "a.bag"), ("ros2", "b")):
        back = load(save(log, tmp_path / name, format=fmt), cache=False)
        assert not back.has_orientation
        pd.testing.assert_frame_equal(back.imu, imu, check_exact=True)


def test_save_refuses_to_overwrite_unless_asked(flight: Log, tmp_path: Path) -> None:
    from estwork.errors import DataError

    path = save(flight, tmp_path / "a.bag", format="ros1")
    with pytest.raises(DataError, match="exists already"):
        save(flight, path, format="ros1")
    save(flight, path, format="ros1", overwrite=True)
    with pytest.raises(DataError, match="Unknown output format"):
        save(flight, tmp_path / "x", format="rosbag3")


def test_tum_writer_and_reader_keep_stamps_to_the_nanosecond(flight: Log, tmp_path: Path) -> None:
    truth = flight.truth
    assert truth is not None
    t_ns = truth.index.to_numpy() + 123  # not a multiple of anything
    write_tum(
        tmp_path / "t.tum",
        t_ns,
        truth[["px", "py", "pz"]].to_numpy(),
        truth[["qx", "qy", "qz", "qw"]].to_numpy(),
    )
    back = read_tum(tmp_path / "t.tum", where="t.tum")
    np.testing.assert_array_equal(back.index.to_numpy(), t_ns)
    np.testing.assert_array_equal(
        back[["px", "py", "pz", "qx", "qy", "qz", "qw"]].to_numpy(),
        truth[["px", "py", "pz", "qx", "qy", "qz", "qw"]].to_numpy(),
    )
    # velocity is differentiated from position: central differences of the circle
    np.testing.assert_allclose(
        back[["vx", "vy"]].to_numpy()[1:-1], truth[["vx", "vy"]].to_numpy()[1:-1], atol=1e-4
    )


def test_tum_written_from_columns_is_byte_for_byte_the_tum_of_rows(flight: Log, tmp_path: Path) -> None:
    truth = flight.truth
    assert truth is not None
    t_ns = truth.index.to_numpy()
    p, q = truth[["px", "py", "pz"]].to_numpy(), truth[["qx", "qy", "qz", "qw"]].to_numpy()
    write_tum(tmp_path / "rows.tum", t_ns, p, q)
    columns = [truth[c].to_numpy() for c in ("px", "py", "pz", "qx", "qy", "qz", "qw")]
    write_tum_columns(tmp_path / "columns.tum", t_ns, columns)
    assert (tmp_path / "columns.tum").read_bytes() == (tmp_path / "rows.tum").read_bytes()
    back = read_tum(tmp_path / "columns.tum", where="columns.tum")
    np.testing.assert_array_equal(back[["px", "py", "pz"]].to_numpy(), p)
    with pytest.raises(ValueError, match="7 columns"):
        write_tum_columns(tmp_path / "bad.tum", t_ns, columns[:3])


def test_canonical_csv_and_parquet_streams_load(flight: Log, tmp_path: Path) -> None:
    flight.imu.reset_index().to_csv(tmp_path / "imu.csv", index=False, float_format="%.17g")
    flight.pose.to_parquet(tmp_path / "pose.parquet")
    imu = load(tmp_path / "imu.csv")
    pd.testing.assert_frame_equal(imu.imu, flight.imu, check_exact=True)
    pose = load(tmp_path / "pose.parquet")
    pd.testing.assert_frame_equal(pose.pose, flight.pose, check_exact=True)
    assert len(pose.imu) == 0


def test_truth_from_a_separate_file_replaces_none(flight: Log, tmp_path: Path) -> None:
    truth = flight.truth
    assert truth is not None
    write_tum(
        tmp_path / "gt.tum",
        truth.index.to_numpy(),
        truth[["px", "py", "pz"]].to_numpy(),
        truth[["qx", "qy", "qz", "qw"]].to_numpy(),
    )
    bare = Log(flight.imu, flight.pose, None, flight.meta)
    bag = save(bare, tmp_path / "a.bag", format="ros1")
    log = load(bag, truth=tmp_path / "gt.tum")
    assert log.truth is not None
    np.testing.assert_array_equal(log.truth["px"].to_numpy(), truth["px"].to_numpy())
    assert log.meta.truth_topic.endswith("gt.tum")


def test_pose_time_offset_shifts_stamps_not_arrivals(flight: Log, tmp_path: Path) -> None:
    bag = save(flight, tmp_path / "a.bag", format="ros1")
    log = load(bag, pose_time_offset_s=-0.135)
    np.testing.assert_array_equal(log.pose.index.to_numpy(), flight.pose.index.to_numpy() - 135_000_000)
    np.testing.assert_array_equal(log.pose["t_recv_ns"].to_numpy(), flight.pose["t_recv_ns"].to_numpy())
    assert log.meta.pose_time_offset_s == -0.135
