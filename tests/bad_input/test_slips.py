"""Slips a flight engineer makes: a damaged chunk, the truth topic named as the pose, a truth of another
log, a tune with nothing to fit, options given twice, late poses mostly dropped, a compare folder reused."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from estwork.io import load, save
from estwork.sim.kinematic import SyntheticSpec, synthetic_log
from tests.bad_input.conftest import assert_one_error
from tests.conftest import sha256_tree


def test_a_bag_with_a_damaged_bz2_chunk_is_one_line(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    log = synthetic_log(SyntheticSpec(duration_s=2.0), seed=3)
    bag = save(log, tmp_path / "z.bag", format="ros1", compress=True)
    data = bytearray(bag.read_bytes())
    at = data.index(b"BZh") + 200  # inside the first chunk's bz2 stream
    data[at : at + 32] = bytes(32)
    bag.write_bytes(bytes(data))
    assert_one_error(cli("info", str(bag), "--no-cache"), 1, "damaged bz2 chunk", "z.bag")


def test_the_truth_topic_named_as_the_pose_is_not_also_taken_as_truth(cli, tiny_bag: Path) -> None:  # type: ignore[no-untyped-def]
    result = cli("info", str(tiny_bag), "--pose-topic", "/ground_truth/odometry", "--no-cache")
    assert result.code == 0, result.err
    assert "pose /ground_truth/odometry" in result.out and "truth - (0)" in result.out
    log = load(tiny_bag, pose_topic="/ground_truth/odometry", truth="/ground_truth/odometry", cache=False)
    assert log.truth is not None and len(log.pose) == len(log.truth)  # both, when asked for both


def test_a_truth_of_another_log_or_clock_is_refused(cli, tiny_bag: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    tum = tmp_path / "relative.txt"  # the right trajectory, stamps counted from 0 instead of the log's clock
    rows = [f"{0.01 * k:.2f} 0 0 1 0 0 0 1" for k in range(100)]
    tum.write_text("\n".join(rows) + "\n")
    out = tmp_path / "run"
    line = assert_one_error(
        cli(
            "replay", str(tiny_bag), "--filter", "ekf", "--truth", str(tum), "--init", "truth", "-o", str(out)
        ),
        1,
        "does not overlap the IMU",
        "relative.txt",
        "0.000 to 0.990 s",
    )
    assert "1700000000.000" in line and not out.exists()


def test_a_tune_whose_replay_fuses_no_pose_says_so_before_it_fits(
    cli, tiny_bag: Path, tmp_path: Path
) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "t"
    argv = [
        "tune",
        str(tiny_bag),
        "--filter",
        "ekf",
        "--oosm",
        "drop",
        "--drop-tolerance",
        "0",
        "-o",
        str(out),
    ]
    assert_one_error(cli(*argv), 1, "fuses no pose update", "nothing to fit", "--oosm drop")
    assert not out.exists() and not (tmp_path / "t.partial").exists()


TWICE = ("--lever-arm", "0,0,0", "--lever-arm", "1,1,1")


@pytest.mark.parametrize(
    "argv",
    [
        ["tune", "{bag}", "--filter", "ekf", "--oosm", "naive", "-o", "{tmp}/t", "--max-iterations", "0"],
        ["tune", "{bag}", "--filter", "ekf", "--oosm", "naive", "-o", "{tmp}/t", "--backend", "bogus"],
        ["compare", "{bag}", "--filters", "ekf", "--oosm", "naive", "-o", "{tmp}/c", "--backend", "bogus"],
        ["tune", "{bag}", "--filter", "ekf", "--oosm", "naive", "-o", "{tmp}/t", *TWICE],
        ["compare", "{bag}", "--filters", "ekf", "--oosm", "naive", "-o", "{tmp}/c", *TWICE],
        ["calibrate", "{bag}", "-o", "{tmp}/k", *TWICE],
    ],
    ids=["iter-0", "tune-backend", "cmp-backend", "tune-lever-2x", "cmp-lever-2x", "calib-lever-2x"],
)  # fmt: skip
def test_an_option_out_of_range_or_given_twice_is_a_usage_error(  # type: ignore[no-untyped-def]
    cli, tiny_bag: Path, tmp_path: Path, argv: list[str]
) -> None:
    result = cli(*(a.format(bag=tiny_bag, tmp=tmp_path) for a in argv))
    assert result.code == 2 and not any(tmp_path.iterdir())


def test_late_poses_mostly_dropped_are_named_in_a_warning(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    log = synthetic_log(SyntheticSpec(duration_s=2.0), seed=3)
    pose = log.pose.copy()
    on_time = pose.index[:5]  # five poses arrive at their stamp, the other 35 are 0.1 s late
    pose.loc[on_time, "t_recv_ns"] = on_time.to_numpy()
    bag = save(dataclasses.replace(log, pose=pose), tmp_path / "late.bag", format="ros1")
    argv = [
        "replay",
        str(bag),
        "--filter",
        "ekf",
        "--init",
        "truth",
        "--oosm",
        "drop",
        "--drop-tolerance",
        "0.01",
    ]
    result = cli(*argv, "-o", str(tmp_path / "r"))
    assert result.code == 0, result.err
    (warning,) = [w for w in result.warnings if "were never applied" in w]
    assert "35 of 40 pose measurements" in warning and "35 dropped" in warning and "reprocess" in warning
    result = cli("replay", str(bag), "--filter", "ekf", "--init", "truth", "-o", str(tmp_path / "ok"))
    assert not [w for w in result.warnings if "never applied" in w]  # reprocess applies them


def test_a_compare_into_a_folder_of_another_compare_says_what_it_leaves_out(  # type: ignore[no-untyped-def]
    cli, tiny_bag: Path, tmp_path: Path
) -> None:
    out = tmp_path / "cmp"
    base = ["compare", str(tiny_bag), "--filters", "ekf", "--init", "truth", "-o", str(out), "-q"]
    assert cli(*base, "--oosm", "naive,reprocess").code == 0
    before = sha256_tree(out / "jobs")
    result = cli(*base, "--oosm", "naive")
    assert result.code == 0
    (warning,) = [w for w in result.warnings if "belong to another compare" in w]
    assert "1 finished job(s)" in warning and "this compare's 1 job(s)" in warning
    assert sha256_tree(out / "jobs") == before  # the earlier job stays as it was


@pytest.mark.parametrize("stamp", ["1700000000500000000", "1700000000500.0"], ids=["ns", "ms"])
def test_a_tum_truth_with_stamps_in_ns_or_ms_says_the_stamps_are_not_seconds(  # type: ignore[no-untyped-def]
    cli, tiny_bag: Path, tmp_path: Path, stamp: str
) -> None:
    tum = tmp_path / "gt.txt"
    tum.write_text(f"# timestamp tx ty tz qx qy qz qw\n{stamp} 0 0 1 0 0 0 1\n")
    assert_one_error(cli("info", str(tiny_bag), "--truth", str(tum)), 1, "reads as seconds", stamp, "gt.txt")


def test_a_euroc_stream_name_with_a_slash_or_the_imu_stream_as_pose(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    log = synthetic_log(SyntheticSpec(duration_s=2.0), seed=3)
    folder = save(log, tmp_path / "eu", format="euroc")
    assert (
        cli("info", str(folder), "--pose-topic", "vicon0/", "--no-cache").code == 0
    )  # tab completion's slash
    assert_one_error(
        cli("info", str(folder), "--pose-topic", "imu0", "--no-cache"),
        1,
        "'imu0'",
        "leica0 (position)",
        "vicon0",
    )


def test_a_runs_config_toml_given_as_a_tuning_says_what_it_is(cli, tiny_bag: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    run = tmp_path / "run"
    assert cli("replay", str(tiny_bag), "--filter", "ekf", "--init", "truth", "-o", str(run), "-q").code == 0
    again = [
        "replay",
        str(tiny_bag),
        "--filter",
        "ekf",
        "--config",
        str(run / "config.toml"),
        "-o",
        str(tmp_path / "b"),
    ]
    assert_one_error(cli(*again), 1, "resolved config.toml, not a tuning file", "[tuning]")


def test_a_report_of_one_run_given_twice_is_refused(cli, tiny_bag: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    run = tmp_path / "run"
    assert cli("replay", str(tiny_bag), "--filter", "ekf", "--init", "truth", "-o", str(run), "-q").code == 0
    result = cli("report", str(run), str(tmp_path / "." / "run"), "-o", str(tmp_path / "rep"))
    assert_one_error(result, 1, "given twice", "run")
    assert not (tmp_path / "rep").exists()


def test_resuming_a_tune_with_the_log_path_written_otherwise_resumes(  # type: ignore[no-untyped-def]
    cli, tiny_bag: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import os

    import estwork.tune

    def interrupted(objective, theta0, **_):  # type: ignore[no-untyped-def]
        objective(theta0)
        raise KeyboardInterrupt

    out = tmp_path / "t"
    argv = ["--filter", "ekf", "--oosm", "naive", "--params", "position_std", "--max-iterations", "2", "-q"]
    with monkeypatch.context() as m:
        m.setattr(estwork.tune, "fit", interrupted)
        assert cli("tune", str(tiny_bag), *argv, "-o", str(out)).code == 130
    monkeypatch.chdir(tiny_bag.parent)
    relative = os.path.join(".", tiny_bag.name)  # the same file, spelled from its folder
    result = cli("tune", relative, *argv, "-o", str(out))
    assert result.code == 0, result.err
    assert json.loads((out / "fit.json").read_text())["fit"]["resumed_evaluations"] == 1


def test_a_number_with_an_underscore_is_refused(cli, tiny_bag: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    result = cli("replay", str(tiny_bag), "--pose-time-offset=1_0", "-o", str(tmp_path / "r"))
    assert result.code == 2 and "expected a number (seconds), got '1_0'" in result.err
    assert not (tmp_path / "r").exists()


def test_every_pose_dropped_points_to_the_drop_tolerance(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    bag = save(synthetic_log(SyntheticSpec(duration_s=2.0), seed=3), tmp_path / "late.bag", format="ros1")
    argv = ["replay", str(bag), "--filter", "ekf", "--init", "truth", "--oosm", "drop"]
    result = cli(*argv, "--drop-tolerance", "0.01", "-o", str(tmp_path / "r"))
    assert result.code == 0, result.err
    (warning,) = [w for w in result.warnings if "no measurement was ever applied" in w]
    assert "40 dropped" in warning and "give a larger one" in warning and "--pose-time-offset" not in warning
