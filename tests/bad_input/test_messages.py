"""Unusable input gets a named warning or one right error line: numbers right, file named."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from estwork.errors import DataError, DataWarning
from estwork.io import load, save
from estwork.io.schema import validate_stream
from estwork.sim.kinematic import SyntheticSpec, synthetic_log
from tests.bad_input.conftest import assert_one_error
from tests.conftest import sha256_tree


def test_nan_in_one_row_counts_one_row() -> None:
    log = synthetic_log(SyntheticSpec(duration_s=1.0), seed=0)
    imu = log.imu.copy()
    imu.iloc[5, imu.columns.get_loc("ax")] = np.nan
    with pytest.raises(
        DataError, match=r"here: 1 imu row\(s\) hold NaN or Inf, first in column 'ax' at row 5"
    ):
        validate_stream(imu, "imu", where="here")


def test_nan_in_three_rows_counts_three() -> None:
    log = synthetic_log(SyntheticSpec(duration_s=1.0), seed=0)
    imu = log.imu.copy()
    for row, col in ((2, "ax"), (4, "wy"), (9, "az")):
        imu.iloc[row, imu.columns.get_loc(col)] = np.inf
    with pytest.raises(DataError, match=r"3 imu row\(s\)"):
        validate_stream(imu, "imu", where="here")


def test_a_zero_quaternion_reports_norm_zero() -> None:
    log = synthetic_log(SyntheticSpec(duration_s=1.0), seed=0)
    pose = log.pose.copy()
    pose.iloc[3, [pose.columns.get_loc(c) for c in ("qx", "qy", "qz", "qw")]] = 0.0
    with pytest.raises(DataError, match=r"\|q\| = 0\b"):
        validate_stream(pose, "pose", where="here")


def test_an_imu_gap_is_a_named_warning() -> None:
    log = synthetic_log(SyntheticSpec(duration_s=4.0), seed=0)
    imu = log.imu.drop(log.imu.index[200:500])  # 1.5 s without IMU at 200 Hz
    with pytest.warns(DataWarning, match=r"1 IMU gap\(s\).*longest 1.51 s"):
        validate_stream(imu, "imu", where="here")


def test_a_tum_file_with_seven_columns_says_so(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "traj.txt"
    path.write_text("1.0 0 0 0 0 0 1\n2.0 0 0 0 0 0 1\n")
    assert_one_error(cli("info", str(path)), 1, "traj.txt", "rows of 7 numbers", "TUM needs 8")


def test_a_missing_truth_file_is_named_as_a_file(cli, tiny_bag: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    result = cli("info", str(tiny_bag), "--truth", str(tmp_path / "gt.txt"))
    assert_one_error(result, 1, "Truth file", "gt.txt", "does not exist")


def test_poses_a_day_off_say_no_measurement_was_applied(cli, tiny_bag: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    before = sha256_tree(tiny_bag)
    result = cli(
        "replay",
        str(tiny_bag),
        "--filter",
        "ekf",
        "-o",
        str(tmp_path / "r"),
        "--pose-time-offset",
        "86400",
        "-q",
    )
    assert result.code == 0, result.err
    assert any("no measurement was ever applied" in w for w in result.warnings), result.err
    assert sha256_tree(tiny_bag) == before


def test_a_log_without_poses_warns_before_replaying(tmp_path: Path) -> None:
    from estwork.filters import default_tuning
    from estwork.io import Log
    from estwork.replay import replay

    log = synthetic_log(SyntheticSpec(duration_s=1.0), seed=0)
    empty = Log(log.imu, log.pose.iloc[:0], log.truth, log.meta)
    with pytest.warns(DataWarning, match="no pose measurements"):
        replay(empty, "ekf", "naive", default_tuning("ekf"))


def test_a_euroc_folder_without_imu0_warns(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    log = synthetic_log(SyntheticSpec(duration_s=1.0), seed=0)
    folder = save(log, tmp_path / "euroc", format="euroc")
    shutil.rmtree(folder / "mav0" / "imu0")
    result = cli("info", str(folder))
    assert any("no imu0/data.csv" in w for w in result.warnings), result.err


@pytest.mark.parametrize(
    ("stream", "old", "new", "needles"),
    [
        # a column renamed to another stream's quantity: the missing one by its EuRoC name
        (
            "imu0",
            "a_RS_S_z [m s^-2]",
            "p_RS_R_z [m]",
            ["no column 'a_RS_S_z [m s^-2]'", "w_RS_S_x [rad s^-1]"],
        ),
        # a name EuRoC does not have: the header this stream needs
        (
            "imu0",
            "a_RS_S_z",
            "acc_z",
            ["unknown column 'acc_z [m s^-2]'", "a EuRoC imu data.csv", "a_RS_S_z"],
        ),
        # one quantity twice
        ("vicon0", "p_RS_R_z", "p_RS_R_y", ["'p_RS_R_y [m]' and 'p_RS_R_y [m]'", "name each once"]),
    ],
    ids=["missing", "unknown", "twice"],
)
def test_a_euroc_header_names_the_file_and_the_euroc_column(  # type: ignore[no-untyped-def]
    cli, tmp_path: Path, stream: str, old: str, new: str, needles: list[str]
) -> None:
    log = synthetic_log(SyntheticSpec(duration_s=1.0), seed=0)
    folder = save(log, tmp_path / "euroc", format="euroc")
    csv = folder / "mav0" / stream / "data.csv"
    header, rest = csv.read_text().split("\n", 1)
    assert old in header
    csv.write_text(header.replace(old, new) + "\n" + rest)
    before = sha256_tree(folder)
    line = assert_one_error(cli("info", str(folder)), 1, str(csv), *needles)
    assert "'az'" not in line and "'pz'" not in line  # estwork's own column names stay inside
    assert sha256_tree(folder) == before


def test_a_value_that_is_no_number_is_named_by_file_column_and_line(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    xsens = tmp_path / "IMU_1.csv"  # descriptive column names; the Euler angles are optional
    xsens.write_text(
        "time,Euler_X,Euler_Y,Euler_Z,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z\n"
        "0,0,0,90,0,0,9.81,1,0,0\n"
        "0.01,,,,0,n/a,9.81,0,1,0\n"
    )
    assert_one_error(
        cli("info", str(xsens)), 1, str(xsens), "column 'Acc_Y' at line 3 holds 'n/a', not a number"
    )
    imu = synthetic_log(SyntheticSpec(duration_s=1.0), seed=0).imu.reset_index()
    canonical = tmp_path / "imu.csv"  # estwork's canonical table, the header on line 1
    text = imu.to_csv(index=False).splitlines()
    fields = text[7].split(",")
    fields[imu.columns.get_loc("ax")] = "abc"
    text[7] = ",".join(fields)
    canonical.write_text("\n".join(text) + "\n")
    assert_one_error(
        cli("info", str(canonical)), 1, str(canonical), "column 'ax' at line 8 holds 'abc', not a number"
    )


def _rewrite_rows(csv: Path, edit) -> None:  # type: ignore[no-untyped-def]
    lines = csv.read_text().split("\n")
    csv.write_text("\n".join(edit(lines)))


def test_one_row_with_a_field_too_many_is_the_row_dropped(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    folder = save(synthetic_log(SyntheticSpec(duration_s=1.0), seed=0), tmp_path / "euroc", format="euroc")
    csv = folder / "mav0" / "imu0" / "data.csv"
    rows = len(csv.read_text().strip().split("\n")) - 1

    def extra(lines: list[str]) -> list[str]:
        lines[49] += ",1.0"  # file line 50
        return lines

    _rewrite_rows(csv, extra)
    result = cli("info", str(folder))
    assert result.code == 0, result.err
    assert any(f"{csv}: dropped 1 row(s) that are not 12 numbers, at lines 50." in w for w in result.warnings)
    with pytest.warns(DataWarning, match="at lines 50"):
        kept = load(folder).imu.shape[0]
    assert kept == rows - 1  # every other row kept (12 columns: t_recv_ns, q_wb)


def test_a_column_empty_in_every_row_is_refused_not_shifted(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    folder = save(synthetic_log(SyntheticSpec(duration_s=1.0), seed=0), tmp_path / "euroc", format="euroc")
    csv = folder / "mav0" / "state_groundtruth_estimate0" / "data.csv"

    def blank_vx(lines: list[str]) -> list[str]:
        out = lines[:1]
        for line in lines[1:]:
            fields = line.split(",")
            if len(fields) > 8:
                fields[8] = ""
            out.append(",".join(fields))
        return out

    _rewrite_rows(csv, blank_vx)
    assert_one_error(
        cli("info", str(folder)), 1, str(csv), "column 9 'v_RS_R_x [m s^-1]' is empty in every row"
    )


def test_a_header_shorter_than_the_rows_is_refused(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    folder = save(synthetic_log(SyntheticSpec(duration_s=1.0), seed=0), tmp_path / "euroc", format="euroc")
    csv = folder / "mav0" / "state_groundtruth_estimate0" / "data.csv"

    def drop_name(lines: list[str]) -> list[str]:
        names = lines[0].split(",")
        del names[8]  # v_RS_R_x: every later name would label the column before its own
        return [",".join(names), *lines[1:]]

    _rewrite_rows(csv, drop_name)
    assert_one_error(
        cli("info", str(folder)), 1, str(csv), "the header names 19 column(s) but the rows hold 20"
    )


def test_a_last_column_empty_in_every_row_and_a_header_alone_are_named(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    folder = save(synthetic_log(SyntheticSpec(duration_s=1.0), seed=0), tmp_path / "euroc", format="euroc")
    imu = folder / "mav0" / "imu0" / "data.csv"
    header = imu.read_text().split("\n", 1)[0]
    _rewrite_rows(imu, lambda lines: [lines[0], *(",".join(ln.split(",")[:-1]) for ln in lines[1:] if ln)])
    last = header.split(",")[-1]
    assert_one_error(cli("info", str(folder)), 1, str(imu), f"column 12 {last!r} is empty in every row")
    imu.write_text(header + "\n")
    assert_one_error(
        cli("info", str(folder)), 1, str(imu), "no data rows (each needs a stamp and 11 numbers)"
    )


def test_a_non_utf8_file_name_loads(cli, tiny_bag: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    import os

    odd = Path(os.fsdecode(os.fsencode(str(tmp_path)) + b"/fl\xffght.bag"))
    shutil.copyfile(tiny_bag, odd)
    assert cli("info", str(odd)).code == 0
    assert cli("info", str(odd)).code == 0  # the second time from the cache


def test_a_bad_ros2_metadata_yaml_is_one_line_naming_the_file(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    log = synthetic_log(SyntheticSpec(duration_s=1.0), seed=0)
    folder = save(log, tmp_path / "r2", format="ros2")
    (folder / "metadata.yaml").write_text("rosbag2_bagfile_information:\n  version: [oops\n")
    before = sha256_tree(folder)
    result = cli("info", str(folder))
    assert_one_error(result, 1, "metadata.yaml", "line 2")
    assert result.err.count("\n") == 1, result.err
    assert sha256_tree(folder) == before


def test_one_line_drops_source_echoes_and_carets() -> None:
    from estwork.errors import one_line

    text = 'while parsing\n  in "<s>", line 2, column 3:\n    version: [x\n    ^\nexpected ]'
    assert one_line(text) == 'while parsing in "<s>", line 2, column 3: expected ]'
    assert one_line("plain") == "plain"


def test_a_damaged_mcap_chunk_names_the_file_and_the_chunk(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    log = synthetic_log(SyntheticSpec(duration_s=5.0), seed=3)
    good = save(log, tmp_path / "good.mcap", format="mcap")
    data = bytearray(good.read_bytes())
    start = len(data) // 5  # inside the first chunk's records
    for i in range(start, start + 64):
        data[i] ^= 0xFF
    bad = tmp_path / "damaged.mcap"
    bad.write_bytes(bytes(data))
    before = sha256_tree(bad)
    result = cli("info", str(bad), "--no-cache")
    line = assert_one_error(result, 1, "damaged.mcap", "chunk at byte", "damaged")
    assert "re-record" in line
    assert sha256_tree(bad) == before


@pytest.mark.parametrize("text", ["T_BS: [this is: not valid\n", "sensor_type: visualization\n"])
def test_an_unreadable_sensor_yaml_warns_that_the_lever_arm_is_lost(cli, tmp_path: Path, text: str) -> None:  # type: ignore[no-untyped-def]
    log = synthetic_log(SyntheticSpec(duration_s=2.0), seed=3)
    folder = save(log, tmp_path / "euroc", format="euroc")
    yaml = folder / "mav0" / "vicon0" / "sensor.yaml"
    yaml.write_text(text)
    before = sha256_tree(folder)
    result = cli("info", str(folder), "--no-cache")
    assert result.code == 0
    assert any("vicon0/sensor.yaml" in w and "--lever-arm" in w for w in result.warnings), result.err
    assert sha256_tree(folder) == before


@pytest.mark.parametrize("damage", ["missing", "folder"])
def test_a_pose_stream_without_its_sensor_yaml_warns_that_the_lever_arm_is_lost(  # type: ignore[no-untyped-def]
    cli, tmp_path: Path, damage: str
) -> None:
    import shutil

    log = synthetic_log(SyntheticSpec(duration_s=2.0), seed=3)
    folder = save(log, tmp_path / "euroc", format="euroc")
    yaml = folder / "mav0" / "vicon0" / "sensor.yaml"
    yaml.unlink()
    if damage == "folder":
        yaml.mkdir()
    before = sha256_tree(folder)
    result = cli("info", str(folder), "--no-cache")
    assert result.code == 0
    want = "is missing" if damage == "missing" else "is not a file"
    assert any("vicon0/sensor.yaml" in w and want in w and "--lever-arm" in w for w in result.warnings), (
        result.err
    )
    assert sha256_tree(folder) == before
    shutil.rmtree(folder)


def test_a_named_imu_csv_missing_a_column_names_it(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    csv = tmp_path / "imu.csv"
    rows = ["time,Acc_X,Acc_Y,Acc_Z,Gyro_X,Gyr_Y,Gyr_Z"] + [
        f"{k * 0.01:.2f},0,0,9.8,0,0,0" for k in range(50)
    ]
    csv.write_text("\n".join(rows) + "\n")
    assert_one_error(cli("info", str(csv)), 1, "imu.csv", "named IMU CSV", "lacks ['gyr_x']")


def test_a_named_csv_time_in_nanoseconds_is_told_apart_from_no_number(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    header = "time,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z"
    csv = tmp_path / "imu.csv"
    csv.write_text(
        "\n".join([header] + [f"{17 * 10**17 + k * 10**7},0,0,9.8,0,0,0" for k in range(20)]) + "\n"
    )
    assert_one_error(cli("info", str(csv)), 1, "imu.csv", "line 2", "are these nanoseconds")
    csv.write_text(
        "\n".join([header, "soon,0,0,9.8,0,0,0"] + [f"{k * 0.01},0,0,9.8,0,0,0" for k in range(20)]) + "\n"
    )
    assert_one_error(cli("info", str(csv)), 1, "imu.csv", "line 2", "not a number: 'soon'")
