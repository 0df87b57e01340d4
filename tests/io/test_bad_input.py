"""Bad input: one clear ``estwork: error:`` line (exit 1) or a warning, never a traceback,
never a modified input."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from rosbags.rosbag1 import Writer as Writer1
from rosbags.typesys import Stores, get_typestore

from estwork.cli import main
from estwork.errors import DataError, DataWarning
from estwork.io import Log, load, save
from estwork.io.messages import LAYOUTS
from estwork.io.rosmsg import encode_bulk
from tests.conftest import sha256_tree


def run_cli(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(args)
    out, err = capsys.readouterr()
    return code, out, err


def expect_error(path: Path, args: list[str], capsys: pytest.CaptureFixture[str], *needles: str) -> str:
    """Run ``estwork info`` on ``path``; it must fail with one error line naming ``needles``."""
    before = sha256_tree(path) if path.exists() else None
    code, _out, err = run_cli(["info", str(path), *args], capsys)
    assert code == 1
    errors = [ln for ln in err.splitlines() if ln.startswith("estwork: error:")]
    assert len(errors) == 1, err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in errors[0], errors[0]
    if before is not None:
        assert sha256_tree(path) == before
    return errors[0]


@pytest.fixture
def bag(flight: Log, tmp_path: Path) -> Path:
    return save(flight, tmp_path / "flight.bag", format="ros1")


def test_missing_path(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    expect_error(tmp_path / "nope.bag", [], capsys, "nope.bag", "does not exist")


def test_empty_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "empty.bag"
    path.touch()
    expect_error(path, [], capsys, "empty.bag", "is empty")


def test_a_file_that_is_no_log(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "notes.bag"
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)) * 4)
    expect_error(path, [], capsys, "notes.bag", "no log estwork knows")


def test_a_folder_that_is_no_log(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "readme.txt").write_text("hello")
    expect_error(tmp_path / "d", [], capsys, "is a folder but no log", "metadata.yaml")


def test_truncated_ros1_bag(bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cut = tmp_path / "cut.bag"
    data = bag.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    expect_error(cut, [], capsys, "cut.bag", "truncated")


def test_truncated_mcap(flight: Log, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = save(flight, tmp_path / "f.mcap", format="mcap")
    cut = tmp_path / "cut.mcap"
    data = path.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    expect_error(cut, [], capsys, "cut.mcap", "truncated or damaged")


@pytest.mark.parametrize("where", [0.3, 0.6, 0.97])
def test_corrupt_bytes_inside_a_bag(
    bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], where: float
) -> None:
    bad = tmp_path / "bad.bag"
    data = bytearray(bag.read_bytes())
    pos = int(len(data) * where)
    data[pos : pos + 64] = b"\xff" * 64
    bad.write_bytes(bytes(data))
    code, _out, err = run_cli(["info", str(bad)], capsys)
    # damage inside float payloads is undetectable and only changes values; anything that
    # breaks structure must be one clear error line
    assert "Traceback" not in err
    if code != 0:
        assert code == 1
        assert err.strip().splitlines()[-1].startswith("estwork: error:")
        assert "bad.bag" in err


def test_missing_topic_lists_the_candidates(bag: Path, capsys: pytest.CaptureFixture[str]) -> None:
    expect_error(bag, ["--imu-topic", "/nope"], capsys, "'/nope' not in", "['/imu']")


def test_unsupported_message_type_for_a_role(bag: Path, capsys: pytest.CaptureFixture[str]) -> None:
    expect_error(bag, ["--pose-topic", "/imu"], capsys, "sensor_msgs/msg/Imu", "must be one of")


def _two_imu_bag(tmp_path: Path) -> Path:
    ts = get_typestore(Stores.ROS1_NOETIC)
    path = tmp_path / "two.bag"
    layout = LAYOUTS["sensor_msgs/msg/Imu"]
    floats = np.zeros((3, layout.n_floats))
    floats[:, 3] = 1.0  # unit quaternion
    rows = encode_bulk(layout, np.arange(1, 4) * 10**7, floats, frame_id="a", cdr=False)
    with Writer1(path) as w:
        for topic in ("/imu_a", "/imu_b"):
            conn = w.add_connection(topic, "sensor_msgs/msg/Imu", typestore=ts)
            for i, row in enumerate(rows):
                w.write(conn, (i + 1) * 10**7, row.tobytes())
        fix = w.add_connection("/fix", "sensor_msgs/msg/NavSatFix", typestore=ts)
        msg = ts.types["sensor_msgs/msg/NavSatFix"](
            header=ts.types["std_msgs/msg/Header"](
                seq=0, stamp=ts.types["builtin_interfaces/msg/Time"](sec=0, nanosec=1), frame_id="g"
            ),
            status=ts.types["sensor_msgs/msg/NavSatStatus"](status=0, service=1),
            latitude=1.0,
            longitude=2.0,
            altitude=3.0,
            position_covariance=np.zeros(9),
            position_covariance_type=0,
        )
        w.write(fix, 10**7, ts.serialize_ros1(msg, "sensor_msgs/msg/NavSatFix"))
    return path


def test_ambiguous_topics_list_the_candidates(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _two_imu_bag(tmp_path)
    with pytest.raises(DataError, match=r"several IMU topic candidates \['/imu_a', '/imu_b'\]"):
        load(path)
    code, out, _err = run_cli(["info", str(path)], capsys)  # info itself still works
    assert code == 0 and "/imu_a" in out and "NavSatFix" in out
    assert len(load(path, imu_topic="/imu_b").imu) == 3


def test_a_topic_of_an_unreadable_type(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _two_imu_bag(tmp_path)
    from estwork.io.bag import open_bag, read_topics

    with open_bag(path, ros1=True) as src, pytest.raises(DataError, match="NavSatFix, which estwork cannot"):
        read_topics(src, ["/fix"])
    expect_error(path, ["--imu-topic", "/imu_a", "--pose-topic", "/fix"], capsys, "NavSatFix")


def _topic_of_two_types(path: Path, *, ros1: bool) -> None:
    """``/pose`` recorded as PoseStamped and as PointStamped, beside an ``/imu``."""
    if ros1:
        ts, writer = get_typestore(Stores.ROS1_NOETIC), Writer1(path)
    else:
        from rosbags.rosbag2 import Writer as Writer2

        ts, writer = get_typestore(Stores.ROS2_HUMBLE), Writer2(path, version=9)
    stamps = np.arange(1, 4) * 10**7
    with writer:
        for topic, msgtype in (
            ("/imu", "sensor_msgs/msg/Imu"),
            ("/pose", "geometry_msgs/msg/PoseStamped"),
            ("/pose", "geometry_msgs/msg/PointStamped"),
        ):
            layout = LAYOUTS[msgtype]
            floats = np.zeros((3, layout.n_floats))
            if msgtype != "geometry_msgs/msg/PointStamped":
                floats[:, 3 if msgtype.endswith("Imu") else 6] = 1.0  # unit quaternions
            conn = writer.add_connection(topic, msgtype, typestore=ts)
            for t, row in zip(
                stamps, encode_bulk(layout, stamps, floats, frame_id="a", cdr=not ros1), strict=True
            ):
                writer.write(conn, int(t), row.tobytes())


@pytest.mark.parametrize("ros1", [True, False], ids=["ros1", "ros2"])
def test_a_topic_recorded_with_two_message_types_names_them(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], ros1: bool
) -> None:
    path = tmp_path / ("two_types.bag" if ros1 else "two_types")
    _topic_of_two_types(path, ros1=ros1)
    expect_error(
        path,
        ["--imu-topic", "/imu", "--pose-topic", "/pose"],
        capsys,
        "'/pose'",
        "2 message types",
        "geometry_msgs/msg/PointStamped, geometry_msgs/msg/PoseStamped",
    )


def _imu_csv(tmp_path: Path, rows: list[str]) -> Path:
    folder = tmp_path / "euroc" / "mav0" / "imu0"
    folder.mkdir(parents=True)
    header = (
        "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
        "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]\n"
    )
    (folder / "data.csv").write_text(header + "\n".join(rows) + "\n")
    return tmp_path / "euroc"


def test_reversed_stamps_name_the_row(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _imu_csv(tmp_path, ["1000,0,0,0,0,0,9.8", "3000,0,0,0,0,0,9.8", "2000,0,0,0,0,0,9.8"])
    expect_error(path, [], capsys, "go backwards", "row 2", "t_ns 2000 after 3000")


def test_exact_duplicate_rows_are_dropped_with_a_warning(tmp_path: Path) -> None:
    path = _imu_csv(tmp_path, ["1000,0,0,0,0,0,9.8", "2000,1,0,0,0,0,9.8", "2000,1,0,0,0,0,9.8"])
    with pytest.warns(DataWarning, match=r"dropped 1 exact duplicate imu row\(s\) at rows 2"):
        log = load(path)
    assert list(log.imu.index) == [1000, 2000]


def test_conflicting_duplicate_stamps_are_an_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _imu_csv(tmp_path, ["1000,0,0,0,0,0,9.8", "2000,1,0,0,0,0,9.8", "2000,2,0,0,0,0,9.8"])
    expect_error(path, [], capsys, "repeat a stamp with different values", "row 2", "t_ns 2000")


@pytest.mark.parametrize("token", ["nan", "inf", "-Inf"])
def test_non_finite_values_name_row_and_column(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], token: str
) -> None:
    path = _imu_csv(tmp_path, ["1000,0,0,0,0,0,9.8", f"2000,0,0,0,0,{token},9.8"])
    expect_error(path, [], capsys, "NaN or Inf", "column 'ay'", "row 1", "t_ns 2000")


def test_junk_rows_are_dropped_with_their_line_numbers(tmp_path: Path) -> None:
    path = _imu_csv(tmp_path, ["1000,0,0,0,0,0,9.8", "2000,0,0,0,0,0,9.8", ",,,,,,", "note,,,,,,"])
    with pytest.warns(DataWarning, match="dropped 2 row.*lines 4-5"):
        log = load(path)
    assert len(log.imu) == 2


def _vicon(tmp_path: Path, q_wxyz: tuple[float, float, float, float]) -> Path:
    folder = tmp_path / "v" / "mav0" / "vicon0"
    folder.mkdir(parents=True)
    w, x, y, z = q_wxyz
    (folder / "data.csv").write_text(
        "#timestamp [ns], p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], "
        "q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z []\n"
        f"1000,0,0,0,1,0,0,0\n2000,0,0,0,{w},{x},{y},{z}\n"
    )
    return tmp_path / "v"


def test_non_unit_quaternions_are_rejected(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    expect_error(_vicon(tmp_path, (1.5, 0, 0, 0)), [], capsys, "not unit norm", "row 1", "|q| = 1.5")


def test_slightly_off_quaternions_are_renormalised_with_a_warning(tmp_path: Path) -> None:
    with pytest.warns(DataWarning, match="renormalised 1 pose quaternion"):
        log = load(_vicon(tmp_path, (1.0001, 0, 0, 0)))
    np.testing.assert_allclose(np.linalg.norm(log.pose[["qx", "qy", "qz", "qw"]].to_numpy(), axis=1), 1.0)


def test_a_measurement_arriving_before_its_stamp_warns(flight: Log, tmp_path: Path) -> None:
    pose = flight.pose.copy()
    pose.iloc[5, pose.columns.get_loc("t_recv_ns")] = pose.index[5] - 2_000_000
    path = save(Log(flight.imu, pose, None, flight.meta), tmp_path / "early.bag", format="ros1")
    with pytest.warns(DataWarning, match=r"1 pose message\(s\) arrive before their stamp.*row 5.*2\.000 ms"):
        load(path)


def test_stamps_out_of_order_in_a_bag_are_sorted_with_a_warning(flight: Log, tmp_path: Path) -> None:
    pose = flight.pose.copy()
    # message 10 is stamped after message 11 but both arrive in order
    t = pose.index.to_numpy().copy()
    t[10], t[11] = t[11], t[10]
    pose.index = pd.Index(t, name="t_ns")
    from estwork.io.bag_write import write_bag

    path = tmp_path / "swap.bag"
    log = Log(flight.imu, pose, None, flight.meta)
    # write_bag does not validate: it writes the stamps as given
    write_bag(log, path, storage="ros1")
    with pytest.warns(DataWarning, match="stamp older than the one before, first message 11"):
        back = load(path)
    assert (np.diff(back.pose.index.to_numpy()) > 0).all()


def test_inputs_are_never_modified_by_a_load(flight: Log, tmp_path: Path, real: Path) -> None:
    folder = tmp_path / "mh01"
    shutil.copytree(real / "euroc_MH_01_easy", folder)
    before = sha256_tree(folder)
    with pytest.warns(DataWarning):
        load(folder)
    assert sha256_tree(folder) == before
