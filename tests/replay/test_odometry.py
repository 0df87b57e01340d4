"""``--odometry-bag``: the online estimate as nav_msgs/Odometry, read back by the official mcap
reader (mcap-ros2-support) and by rosbags, values equal to the estimates."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from estwork.cli import main
from estwork.conventions import quat_to_rotmat_batch
from estwork.eval import with_nees
from estwork.filters import default_tuning
from estwork.io import Log, save
from estwork.replay import Estimates, replay
from estwork.replay.odometry import UNKNOWN_VAR, odometry_storage, write_odometry_bag
from estwork.sim.kinematic import SyntheticSpec, synthetic_log


@pytest.fixture(scope="module")
def log() -> Log:
    return synthetic_log(SyntheticSpec(duration_s=2.0), seed=2)


@pytest.fixture(scope="module")
def eskf_run(log: Log) -> Estimates:
    tuning = default_tuning("eskf").with_lever_arm((0.03, -0.07, 0.1))
    return with_nees(replay(log, "eskf", "naive", tuning, init="truth"), log.truth)


def _read_mcap(path: Path) -> list[tuple[str, int, object]]:
    pytest.importorskip("mcap_ros2")
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with path.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        return [
            (channel.topic, message.log_time, decoded)
            for _schema, channel, message, decoded in reader.iter_decoded_messages()
        ]


def test_mcap_reader_decodes_the_estimate_with_its_covariances(
    log: Log, eskf_run: Estimates, tmp_path: Path
) -> None:
    path = write_odometry_bag(tmp_path / "odom.mcap", eskf_run, log)
    msgs = _read_mcap(path)
    s = eskf_run.states
    assert len(msgs) == len(s)
    assert {topic for topic, _, _ in msgs} == {"/estwork/odometry"}
    stamps = np.array([m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for _, _, m in msgs])
    np.testing.assert_array_equal(stamps, s.index.to_numpy())
    log_times = np.array([t for _, t, _ in msgs])
    np.testing.assert_array_equal(log_times, log.imu.loc[s.index, "t_recv_ns"].to_numpy())
    m0 = msgs[0][2]
    assert m0.header.frame_id == "world" and m0.child_frame_id == "base_link"
    p = np.array(
        [[m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z] for _, _, m in msgs]
    )
    np.testing.assert_array_equal(p, s[["px", "py", "pz"]].to_numpy())
    q = np.array([[getattr(m.pose.pose.orientation, a) for a in "xyzw"] for _, _, m in msgs])
    np.testing.assert_array_equal(q, s[["qx", "qy", "qz", "qw"]].to_numpy())
    # REP 105: the twist is in the child frame, v_b = R_wbᵀ v_w
    R_wb = quat_to_rotmat_batch(q)
    v_b = np.array([[getattr(m.twist.twist.linear, a) for a in "xyz"] for _, _, m in msgs])
    v_w = np.einsum("nij,nj->ni", R_wb, v_b)
    np.testing.assert_allclose(v_w, s[["vx", "vy", "vz"]].to_numpy(), atol=1e-12)
    w_b = np.array([[getattr(m.twist.twist.angular, a) for a in "xyz"] for _, _, m in msgs])
    gyro = log.imu.loc[s.index, ["wx", "wy", "wz"]].to_numpy()
    np.testing.assert_allclose(w_b, gyro - s[["bgx", "bgy", "bgz"]].to_numpy(), atol=1e-15)
    pose_cov = np.array([np.asarray(m.pose.covariance).reshape(6, 6) for _, _, m in msgs])
    twist_cov = np.array([np.asarray(m.twist.covariance).reshape(6, 6) for _, _, m in msgs])
    assert eskf_run.pv_cov is not None
    np.testing.assert_allclose(pose_cov[:, :3, :3], eskf_run.pv_cov[:, :3, :3], rtol=1e-15)
    np.testing.assert_allclose(
        np.diagonal(pose_cov[:, :3, :3], axis1=1, axis2=2), s[["var_px", "var_py", "var_pz"]]
    )
    # the attitude block is the body δθ covariance rotated into the world: its trace is kept
    np.testing.assert_allclose(
        np.trace(pose_cov[:, 3:, 3:], axis1=1, axis2=2),
        s[["var_thx", "var_thy", "var_thz"]].sum(axis=1),
        rtol=1e-12,
    )
    np.testing.assert_allclose(pose_cov, np.transpose(pose_cov, (0, 2, 1)), atol=1e-18)
    v_cov_w = R_wb @ twist_cov[:, :3, :3] @ np.transpose(R_wb, (0, 2, 1))
    np.testing.assert_allclose(v_cov_w, eskf_run.pv_cov[:, 3:, 3:], rtol=1e-9, atol=1e-15)
    np.testing.assert_array_equal(np.diagonal(twist_cov[:, 3:, 3:], axis1=1, axis2=2), UNKNOWN_VAR)


def test_an_odometry_bag_name_that_names_no_bag_is_refused(tmp_path: Path) -> None:
    from estwork.errors import OutputError

    with pytest.raises(OutputError, match=r"odom\.txt.*odom\.bag, odom\.mcap or odom/"):
        odometry_storage(tmp_path / "odom.txt")
    assert odometry_storage(tmp_path / "ODOM.BAG") == "ros1"


def test_ros1_and_ros2_bags_read_back_with_rosbags(log: Log, eskf_run: Estimates, tmp_path: Path) -> None:
    from rosbags.highlevel import AnyReader

    for name, storage in (("odom.bag", "ros1"), ("odom_ros2", "sqlite3")):
        path = tmp_path / name
        assert odometry_storage(path) == storage
        write_odometry_bag(path, eskf_run, log)
        with AnyReader([path]) as reader:
            (conn,) = reader.connections
            assert conn.msgtype == "nav_msgs/msg/Odometry"
            rows = [reader.deserialize(raw, conn.msgtype) for conn, _t, raw in reader.messages()]
        assert len(rows) == len(eskf_run.states)
        last = rows[-1]
        assert last.pose.pose.position.x == eskf_run.states["px"].iloc[-1]
        assert last.pose.covariance[0] == eskf_run.states["var_px"].iloc[-1]


def test_filters_without_attitude_take_the_imu_orientation_and_mark_it_unknown(
    log: Log, tmp_path: Path
) -> None:
    est = replay(log, "ekf", "naive", default_tuning("ekf"), init="truth")
    msgs = _read_mcap(write_odometry_bag(tmp_path / "ekf.mcap", est, log))
    q = np.array([[getattr(m.pose.pose.orientation, a) for a in "xyzw"] for _, _, m in msgs])
    np.testing.assert_array_equal(q, log.imu.loc[est.states.index, ["qx", "qy", "qz", "qw"]].to_numpy())
    cov = np.asarray(msgs[0][2].pose.covariance).reshape(6, 6)
    np.testing.assert_array_equal(np.diag(cov)[3:], UNKNOWN_VAR)


def test_replay_cli_writes_the_odometry_bag_and_refuses_an_existing_one(
    log: Log, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = save(log, tmp_path / "f.bag", format="ros1")
    odom = tmp_path / "odom.mcap"
    args = ["replay", str(bag), "--filter", "eskf", "--oosm", "naive", "--init", "truth", "-q"]
    assert main([*args, "-o", str(tmp_path / "run"), "--odometry-bag", str(odom)]) == 0, (
        capsys.readouterr().err
    )
    states = pd.read_parquet(tmp_path / "run" / "estimates.parquet")
    msgs = _read_mcap(odom)
    assert len(msgs) == len(states)
    assert msgs[-1][2].pose.pose.position.z == states["pz"].iloc[-1]
    capsys.readouterr()
    assert main([*args, "-o", str(tmp_path / "run2"), "--odometry-bag", str(odom)]) == 1
    assert "exists" in capsys.readouterr().err
    assert not (tmp_path / "run2").exists()  # refused before the work


@pytest.mark.parametrize("name", ["odom.bag", "odom.mcap", "odom_ros2"])
def test_an_odometry_bag_that_appears_while_the_replay_runs_is_left_alone(
    log: Log, eskf_run: Estimates, tmp_path: Path, name: str
) -> None:
    """Checked absent at the start, somebody else's at the end: kept; estwork's bag set aside."""
    import os

    from estwork.errors import OutputError
    from estwork.outputs import check_output

    path = tmp_path / name
    check_output(path, kind="odometry bag")
    path.write_text("recorded by somebody else")
    with pytest.raises(OutputError, match="appeared"):
        write_odometry_bag(path, eskf_run, log)
    assert path.read_text() == "recorded by somebody else"
    kept = [p for p in tmp_path.iterdir() if f"estwork-{os.getpid()}" in p.name]
    assert len(kept) == 1 and kept[0] != path
