"""``estwork replay --pose-topic A --pose-topic B``: two pose sensors through the command line."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pandas as pd
import pytest

from estwork.cli import main
from estwork.io import save
from estwork.io.log import with_pose_streams
from estwork.sim.kinematic import SyntheticSpec, pose_stream_from_truth, synthetic_log
from estwork.sim.params import PoseSensorParams

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

GNSS = PoseSensorParams(
    rate_hz=5.0, delay_s=0.25, position_std_m=0.05, p_bs_m=(-0.4, 0.3, 0.5), topic="/gnss", position_only=True
)


@pytest.fixture(scope="module")
def two_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    log = synthetic_log(SyntheticSpec(duration_s=4.0, pose_delay_s=0.03), seed=5)
    assert log.truth is not None
    log = with_pose_streams(log, [pose_stream_from_truth(log.truth, GNSS, seed=6)])
    return save(log, tmp_path_factory.mktemp("two") / "two.bag", format="ros1")


def _replay(bag: Path, out: Path, *extra: str) -> int:
    args = ["replay", str(bag), "--filter", "eskf", "--oosm", "reprocess", "--init", "truth", "-o", str(out)]
    return main([*args, "--quiet", *extra])


def test_two_pose_topics_replay_both_sensors(two_bag: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    extra = ["--pose-topic", "/pose", "--pose-topic", "/gnss", "--lever-arm", "0.03,-0.07,0.1"]
    code = _replay(two_bag, out, *extra, "--lever-arm=-0.4,0.3,0.5")
    assert code == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["sensor0_topic"] == "/pose" and m["sensor1_topic"] == "/gnss"
    assert m["sensor1_updates_applied"] >= 15  # 5 Hz over 4 s, less those arriving after the end
    inn = pd.read_parquet(out / "innovations.parquet")
    assert set(inn["sensor"]) == {0, 1}
    config = tomllib.loads((out / "config.toml").read_text())
    assert config["pose_topics"] == ["/pose", "/gnss"]
    assert config["pose_time_offsets_s"] == [0.0, 0.0]
    (table,) = config["tuning"]["sensors"]
    assert table["topic"] == "/gnss" and table["lever_arm_m"] == [-0.4, 0.3, 0.5]
    assert config["provenance"]["sensor_lever_arm_m"]["/gnss"] == "cli:--lever-arm"


def test_the_second_sensors_extrinsic_comes_from_the_log_without_a_lever_arm(
    two_bag: Path, tmp_path: Path
) -> None:
    out = tmp_path / "run"
    assert _replay(two_bag, out, "--pose-topic", "/pose", "--pose-topic", "/gnss") == 0
    config = tomllib.loads((out / "config.toml").read_text())
    assert config["provenance"]["sensor_lever_arm_m"]["/gnss"].startswith("data:")


def test_a_tuning_file_with_sensor_tables_sets_each_sensors_noise(two_bag: Path, tmp_path: Path) -> None:
    toml = tmp_path / "t.toml"
    toml.write_text('[[sensors]]\ntopic = "/gnss"\nposition_std_m = 0.05\ntime_offset_s = 0.002\n')
    out, wrong = tmp_path / "run", tmp_path / "wrong"
    both = ["--pose-topic", "/pose", "--pose-topic", "/gnss"]
    assert _replay(two_bag, out, *both, "--config", str(toml)) == 0
    assert _replay(two_bag, wrong, *both) == 0
    good = json.loads((out / "metrics.json").read_text())["sensor1_nis_mean"]
    bad = json.loads((wrong / "metrics.json").read_text())["sensor1_nis_mean"]
    assert good < 10 < bad  # σ 5 cm against the 1 cm of [measurement]
    inn = pd.read_parquet(out / "innovations.parquet")
    assert (inn[inn["sensor"] == 1]["lag_ns"] == 248_000_000).all()


def test_one_pose_topic_runs_as_before(two_bag: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert _replay(two_bag, out, "--pose-topic", "/pose", "--backend", "auto") == 0
    m = json.loads((out / "metrics.json").read_text())
    assert "sensor1_topic" not in m
    assert "pose_topics" not in tomllib.loads((out / "config.toml").read_text())


def test_the_truth_topic_given_as_a_second_pose_sensor_is_one_line(
    two_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from estwork.io import load

    truth_topic = load(two_bag, pose_topic="/pose").meta.truth_topic
    assert truth_topic
    capsys.readouterr()
    assert _replay(two_bag, tmp_path / "run", "--pose-topic", "/pose", "--pose-topic", truth_topic) == 1
    err = capsys.readouterr().err.strip()
    assert f"topic {truth_topic!r} is both the log's truth and pose sensor 2" in err and "\n" not in err
    assert not (tmp_path / "run").exists()
