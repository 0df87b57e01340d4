"""The real recordings in ../shared/real (skipped when absent)."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from estwork.errors import DataError, DataWarning
from estwork.io import inventory, load, read_truth_file
from estwork.io.bag import NEEDED_FIELDS, open_bag, read_topics
from estwork.io.rosmsg import LAYOUTS, floats_from_message

pytestmark = pytest.mark.real

RL = "robot_localization_bags"
BAGS = {
    f"{RL}/ros2_1cb9533/test/test1.bag": {
        "/imu/data": 11865,
        "/husky_velocity_controller/odom": 3952,
        "/fix": 989,
    },
    f"{RL}/commit_8d92fd0/test/test1.bag": {
        "/xsens/imu_data": 13334,
        "/my_odometry2imu/imu_data": 13333,
        "/wheel_odometry": 1294,
        "/stereo_odometer/odometry": 1313,
    },
    f"{RL}/commit_a70974d/test/test3.bag": {"/ardrone/imu": 23093, "/ardrone/odometry/raw": 23089},
}


def test_mh01_spreadsheet_file_loads_with_warnings_naming_rows_and_precision(real: Path) -> None:
    with pytest.warns(DataWarning) as record:
        log = load(real / "euroc_MH_01_easy")
    texts = " | ".join(str(w.message) for w in record)
    assert "dropped 7 row(s)" in texts and "36822-36828" in texts
    assert "resolution is 10000 ns" in texts
    assert len(log.imu) == 36820
    assert log.imu.index[0] == 1403636579758560000  # 1.40363657975856E+018, parsed exactly
    assert log.imu.index[-1] == 1403636763853560000
    np.testing.assert_array_equal(
        log.imu.iloc[0][["wx", "wy", "wz", "ax", "ay", "az"]].to_numpy(),
        [-0.0991347015, 0.1473057889, 0.0272271363, 8.1476917083, -0.3759215833, -2.40262925],
    )
    # the Leica is position only, with its prism lever arm from sensor.yaml
    assert log.meta.pose_topic == "leica0" and not log.pose_has_orientation
    assert len(log.pose) == 3099
    assert log.pose.index[0] == 1403636578922881280
    np.testing.assert_allclose(log.meta.p_bs, [0.0748903, -0.0184772, -0.120209])
    assert not log.has_orientation  # EuRoC's IMU reports no attitude


def test_mh01_leica_with_clock_offset_and_tum_truth(real: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DataWarning)
        log = load(
            real / "euroc_MH_01_easy",
            pose_time_offset_s=-0.135,
            truth=real / "euroc_MH_01_easy/ov_data/euroc_mav/MH_01_easy.txt",
        )
    assert log.pose.index[0] == 1403636578922881280 - 135_000_000
    assert log.truth is not None and len(log.truth) == 36382
    assert log.truth.index[0] == 1403636580838560000
    # the prism is the truth pose moved by the lever arm: a few mm once the clock is fixed
    from estwork.conventions import rotate_batch

    t = log.truth
    inside = (log.pose.index > t.index[0]) & (log.pose.index < t.index[-1])
    stamps = log.pose.index[inside].to_numpy()
    k = np.searchsorted(t.index.to_numpy(), stamps)
    p_ws = t[["px", "py", "pz"]].to_numpy()[k] + rotate_batch(
        t[["qx", "qy", "qz", "qw"]].to_numpy()[k], np.tile(log.meta.p_bs, (len(k), 1))
    )
    err = np.linalg.norm(p_ws - log.pose.loc[inside, ["px", "py", "pz"]].to_numpy(), axis=1)
    assert np.median(err) < 0.01


def test_v101_and_v102_counts_spans_and_truth(real: Path) -> None:
    v101 = load(real / "euroc_V1_01_easy")
    assert len(v101.imu) == 29120 and len(v101.pose) == 0 and v101.truth is None
    assert v101.imu.index[0] == 1403715273262142976
    assert abs((v101.imu.index[-1] - v101.imu.index[0]) * 1e-9 - 145.595) < 1e-3
    v102 = load(real / "euroc_V1_02_medium")
    assert len(v102.imu) == 7999 and v102.imu.index[0] == 1403715523912140000
    assert v102.truth is not None and len(v102.truth) == 3340
    assert {"bax", "bgz", "vx"} <= set(v102.truth.columns)
    gt = read_truth_file(real / "euroc_V1_02_medium/V102_groundtruth.csv")
    assert len(gt) == 16702 and gt.index[0] == 1403715524907143168
    # EuRoC stores w, x, y, z: the loader reorders to x, y, z, w (and renormalises the
    # 6-decimal values, hence the tolerance)
    np.testing.assert_allclose(
        gt.iloc[0][["qw", "qx", "qy", "qz"]].to_numpy(), [0.161996, 0.789985, -0.205376, 0.554528], atol=2e-6
    )
    ov = read_truth_file(real / "euroc_V1_01_easy/ov_data/euroc_mav/V1_01_easy.csv")
    assert len(ov) == 2895 and {"bax", "bgx"} <= set(ov.columns)


@pytest.mark.parametrize("rel", sorted(BAGS), ids=lambda r: r.split("/")[1])
def test_robot_localization_bags_topics_counts_and_values_match_rosbags(real: Path, rel: str) -> None:
    path = real / rel
    inv = inventory(path)
    assert {s.name: s.count for s in inv.streams} == BAGS[rel]
    with open_bag(path, ros1=True) as src:
        decodable = [t for t, m in src.topics.items() if m in LAYOUTS]
        data = read_topics(src, decodable)
    with AnyReader([path]) as reader:
        for topic in decodable:
            conns = reader.topics[topic].connections
            layout = LAYOUTS[reader.topics[topic].msgtype]
            fields = list(NEEDED_FIELDS[layout.msgtype])
            ref_t, ref_recv, ref_f = [], [], []
            for conn, log_ns, raw in reader.messages(connections=conns):
                t, f, _fr, _ch = floats_from_message(reader.deserialize(raw, conn.msgtype), layout)
                ref_t.append(t)
                ref_recv.append(log_ns)
                ref_f.append(f[fields])
            dec = data[topic].decoded
            np.testing.assert_array_equal(dec.t_ns, ref_t)
            np.testing.assert_array_equal(dec.t_recv_ns, ref_recv)
            np.testing.assert_array_equal(dec.floats, np.array(ref_f))


def test_two_imu_topics_are_ambiguous_and_the_error_lists_them(real: Path) -> None:
    path = real / f"{RL}/commit_8d92fd0/test/test1.bag"
    with pytest.raises(DataError, match=r"several IMU topic candidates .*/xsens/imu_data.*--imu-topic"):
        load(path)
    log = load(path, imu_topic="/xsens/imu_data", pose_topic="/wheel_odometry")
    assert len(log.imu) == 13334 and len(log.pose) == 1294


def test_a_stream_with_conflicting_duplicate_stamps_is_refused_with_its_row(real: Path) -> None:
    path = real / f"{RL}/commit_8d92fd0/test/test1.bag"
    with (
        pytest.warns(DataWarning, match="stamp older than the one before"),
        pytest.raises(
            DataError,
            match=r"repeat a stamp with different values, first at row 15 \(t_ns 1408542245723026752\)",
        ),
    ):
        load(path, imu_topic="/my_odometry2imu/imu_data", pose_topic="/wheel_odometry")


def test_ardrone_odometry_with_zero_quaternions_reads_as_position_only(real: Path) -> None:
    with pytest.warns(DataWarning, match=r"\(0, 0, 0, 0\)"):
        log = load(real / f"{RL}/commit_a70974d/test/test3.bag")
    assert not log.pose_has_orientation
    assert len(log.imu) == 23093 and log.has_orientation
    assert log.meta.frame_ids["imu"] == "base_link"


def test_husky_bag_loads_with_covariances_and_delays(real: Path) -> None:
    log = load(real / f"{RL}/ros2_1cb9533/test/test1.bag")
    assert log.meta.imu_topic == "/imu/data" and log.meta.pose_topic == "/husky_velocity_controller/odom"
    delay_s = (log.imu["t_recv_ns"] - log.imu.index).median() * 1e-9
    assert 0.02 < delay_s < 0.03


@pytest.mark.parametrize(
    "rel",
    [
        "euroc_MH_01_easy",
        "euroc_V1_01_easy",
        "euroc_V1_02_medium",
        "euroc_MH_01_easy/ov_data/euroc_mav/MH_01_easy.txt",
        "euroc_V1_01_easy/ov_data/euroc_mav/V1_01_easy.csv",
        "euroc_V1_01_easy/ov_data/euroc_mav/V1_01_easy_original.txt",
        "euroc_V1_02_medium/V102_groundtruth.csv",
        "euroc_V1_02_medium/mav0/imu0/data.csv",
        "blackbird_clover_yawForward_maxSpeed5p0/test/stamped_groundtruth_imu.txt",
        *BAGS,
    ],
)
def test_info_works_on_the_real_logs(real: Path, rel: str, capsys: pytest.CaptureFixture[str]) -> None:
    from estwork.cli import main

    assert main(["info", str(real / rel)]) == 0
    out = capsys.readouterr().out
    assert "count" in out and "truth:" in out
