"""The format registry and the message specs: one record each, used by load, inventory, save and the CLI."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from estwork.cli import build_parser, main
from estwork.io import Log, bag_raw, inventory, load, save
from estwork.io import bag as bagio
from estwork.io.format import Format, Probe, ReadRequest, Streams, single_stream
from estwork.io.formats import FORMATS, detect_format, writable_formats
from estwork.io.messages import SPECS, MessageRole, TopicRole, spec_for, topic_role
from estwork.io.rosmsg import BulkDecodeError
from estwork.io.schema import make_frame
from tests.io.test_roundtrip import assert_same_streams

OUT_NAMES = {"ros1": "log.bag"}
READ_AS = {"ros1": {"ros1"}, "ros2": {"ros2"}, "mcap": {"ros2"}, "euroc": {"euroc"}, "parquet": {"parquet"}}


@pytest.mark.parametrize("name", writable_formats())
def test_every_writable_format_reads_back_through_the_registry(
    flight: Log, tmp_path: Path, name: str
) -> None:
    path = save(flight, tmp_path / OUT_NAMES.get(name, f"log_{name}"), format=name)
    assert detect_format(path) in READ_AS[name]
    assert_same_streams(flight, load(path, cache=False))


def test_cli_format_choices_are_the_writable_formats_of_the_registry() -> None:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for command in ("sample", "simulate"):
        p = sub.choices[command]  # type: ignore[index]
        fmt = next(a for a in p._actions if a.dest == "format")
        assert tuple(fmt.choices) == writable_formats()
    assert set(writable_formats()) == {"ros1", "ros2", "mcap", "euroc", "parquet"}


def _read_toy(path: Path, request: ReadRequest) -> Streams:
    del request
    t_ns = np.array([int(v) for v in path.read_text().split()[1:]], dtype=np.int64)
    frame = make_frame(
        t_ns, {"t_recv_ns": t_ns, "px": np.zeros(len(t_ns)), "py": np.ones(len(t_ns)), "pz": t_ns * 0.0}
    )
    return single_stream(path, "toy", "position", frame)


def test_a_new_format_is_one_registry_entry(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    toy = Format("toy", "a test format", lambda p: p.head.startswith(b"TOY"), _read_toy)
    monkeypatch.setitem(FORMATS, "toy", toy)
    path = tmp_path / "stamps.toy"
    path.write_text("TOY 10 20 30\n")
    log = load(path)
    assert detect_format(path) == "toy"
    assert log.pose.index.tolist() == [10, 20, 30]
    assert log.meta.format == "toy"
    inv = inventory(path)
    assert inv.format == "toy"
    assert [(s.name, s.role, s.count) for s in inv.streams] == [("stamps.toy", "position", 3)]


def test_detection_probes_each_input_once_in_registry_order(tmp_path: Path) -> None:
    path = tmp_path / "traj.txt"
    path.write_text("# t x y z qx qy qz qw\n1.0 0 0 0 0 0 0 1\n")
    probe = Probe(path, is_dir=False, head=path.read_bytes(), lines=tuple(path.read_text().splitlines()))
    matches = [f.name for f in FORMATS.values() if f.detect(probe)]
    assert matches[0] == "tum"
    assert detect_format(path) == "tum"


def test_every_message_spec_names_floats_of_its_own_layout() -> None:
    for name, spec in SPECS.items():
        assert spec.name == name
        assert spec_for(spec.ros1_name) is spec
        assert len(set(spec.fields)) == len(spec.fields)
        assert all(0 <= f < spec.layout.n_floats for f in spec.fields)
        assert len(set(spec.column_names)) == len(spec.column_names)
        if spec.role in (MessageRole.POSE, MessageRole.POSITION):
            assert spec.has("px", "py", "pz")
        if spec.role is MessageRole.POSE:
            assert spec.has("qx", "qy", "qz", "qw")


def test_topic_roles_follow_type_and_name() -> None:
    assert topic_role("/imu", "sensor_msgs/msg/Imu") is TopicRole.IMU
    assert topic_role("/leica/position", "geometry_msgs/msg/PointStamped") is TopicRole.POSITION
    assert topic_role("/ground_truth/odometry", "nav_msgs/msg/Odometry") is TopicRole.TRUTH
    assert topic_role("/ground_truth/odometry/bias_gyro", "geometry_msgs/msg/Vector3Stamped") is (
        TopicRole.TRUTH_BIAS_GYRO
    )
    assert topic_role("/wind", "geometry_msgs/msg/Vector3Stamped") is TopicRole.OTHER
    assert topic_role("/pose/extrinsic", "geometry_msgs/msg/TransformStamped") is TopicRole.EXTRINSIC
    assert topic_role("/fix", "sensor_msgs/msg/NavSatFix") is TopicRole.OTHER


def test_a_bulk_decode_fallback_gives_the_same_log_and_logs_why(
    flight: Log, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    path = save(flight, tmp_path / "f.bag", format="ros1")
    bulk = load(path, cache=False)

    def refuse(*args: object, **kwargs: object) -> None:
        msg = "payload layout differs (test)"
        raise BulkDecodeError(msg)

    monkeypatch.setattr(bagio, "decode_bulk", refuse)
    with caplog.at_level(logging.DEBUG, logger="estwork.io"):
        slow = load(path, cache=False)
    assert_same_streams(bulk, slow)
    assert "falls back to rosbags' deserialize: payload layout differs (test)" in caplog.text


def test_verbose_prints_the_fallback_reason(
    flight: Log, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    path = save(flight, tmp_path / "f.bag", format="ros1")

    def refuse(*args: object, **kwargs: object) -> None:
        msg = "payload layout differs (test)"
        raise BulkDecodeError(msg)

    monkeypatch.setattr(bagio, "decode_bulk", refuse)
    # --no-cache: a second info of the same bag reads its streams from the cache, decoding nothing
    assert main(["info", "--no-cache", str(path)]) == 0
    assert "estwork: debug:" not in capsys.readouterr().err
    assert main(["--verbose", "info", "--no-cache", str(path)]) == 0
    assert "estwork: debug:" in capsys.readouterr().err
    assert logging.getLogger("estwork.io").level == logging.NOTSET


def test_mcap_chunks_without_a_message_index_are_scanned_to_the_same_log(
    flight: Log, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    path = save(flight, tmp_path / "f.mcap", format="mcap")
    indexed = load(path, cache=False)
    monkeypatch.setattr(bag_raw, "_mcap_message_index", lambda *a: None)
    with caplog.at_level(logging.DEBUG, logger="estwork.io"):
        scanned = load(path, cache=False)
    assert_same_streams(indexed, scanned)
    assert "no usable message index" in caplog.text
    pd.testing.assert_index_equal(indexed.imu.index, scanned.imu.index)
