"""Tuning precedence (--config > the data's description > filter defaults) and provenance."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from estwork.errors import ConfigError
from estwork.filters.registry import default_tuning
from estwork.filters.tuning import SEED_EKF
from estwork.io import Log, load
from estwork.io.log import LogMeta
from estwork.io.sensors import ImuNoise, SensorDescription, describe_euroc, describe_log
from estwork.replay.sources import data_layer, resolve_tuning
from tests.conftest import ARRIVAL_PERIODS_MS, leica_folder

_DESC = SensorDescription(
    imu=ImuNoise(
        {"accel_noise_density_mps2_per_rthz": 5.0e-3, "gyro_noise_density_radps_per_rthz": 2.0e-4},
        "mav0/imu0/sensor.yaml",
    )
)


def _log(flight: Log) -> Log:
    meta = LogMeta(source="seq", format="euroc", pose_topic="leica0", p_bs=(0.1, 0.2, 0.3))
    return Log(flight.imu, flight.pose, flight.truth, meta)


def test_without_config_the_data_overrides_the_filter_defaults_and_says_so(flight: Log) -> None:
    r = resolve_tuning("eskf", data=data_layer(_DESC, _log(flight)))
    assert r.tuning.process.accel_noise_density_mps2_per_rthz == 5.0e-3
    assert r.tuning.lever_arm_m == (0.1, 0.2, 0.3)
    p = r.provenance
    assert p["process.accel_noise_density_mps2_per_rthz"] == "data:mav0/imu0/sensor.yaml"
    assert p["lever_arm_m"] == "data:seq (leica0)"
    assert p["process.accel_bias_rw_mps3_per_rthz"] == "default:eskf"
    assert p["measurement.position_std_m"] == "default:eskf"


def test_config_values_beat_the_data_and_unset_ones_fall_through(flight: Log, tmp_path: Path) -> None:
    cfg = tmp_path / "t.toml"
    cfg.write_text(
        "lever_arm_m = []\n[process]\naccel_noise_density_mps2_per_rthz = 0.02\n"
        "[measurement]\nposition_std_m = 0.002\n"
    )
    r = resolve_tuning("eskf", config=cfg, data=data_layer(_DESC, _log(flight)))
    assert r.tuning.process.accel_noise_density_mps2_per_rthz == 0.02
    assert r.tuning.process.gyro_noise_density_radps_per_rthz == 2.0e-4  # from the data
    assert r.tuning.measurement.position_std_m == 0.002
    assert r.provenance["process.accel_noise_density_mps2_per_rthz"] == f"config:{cfg}"
    assert r.provenance["process.gyro_noise_density_radps_per_rthz"] == "data:mav0/imu0/sensor.yaml"
    assert r.provenance["process.accel_bias_rw_mps3_per_rthz"] == "default:eskf"  # the filter's default
    assert r.tuning.lever_arm_m == (0.1, 0.2, 0.3)  # an empty list in the file means "from the log"


@pytest.mark.parametrize("name", ["ekf", "eskf"])
def test_an_empty_config_is_no_config(flight: Log, tmp_path: Path, name: str) -> None:
    """A config file fills in only what it sets: the rest is the filter's own defaults, as without one."""
    cfg = tmp_path / "empty.toml"
    cfg.write_text("# nothing set\n")
    data = data_layer(_DESC, _log(flight))
    with_file = resolve_tuning(name, config=cfg, data=data)
    without = resolve_tuning(name, config=None, data=data)
    assert with_file.tuning == without.tuning
    assert with_file.provenance == without.provenance


def test_overrides_beat_the_config(flight: Log, tmp_path: Path) -> None:
    cfg = tmp_path / "t.toml"
    cfg.write_text("lever_arm_m = [1.0, 1.0, 1.0]\n")
    r = resolve_tuning(
        "eskf",
        config=cfg,
        data=data_layer(_DESC, _log(flight)),
        overrides={"lever_arm_m": ([0.0, 0.0, 0.5], "cli:--lever-arm")},
    )
    assert r.tuning.lever_arm_m == (0.0, 0.0, 0.5)
    assert r.provenance["lever_arm_m"] == "cli:--lever-arm"


def test_a_density_from_the_data_drops_the_default_step_variance_that_would_hide_it(flight: Log) -> None:
    assert SEED_EKF.process.velocity_step_var_m2ps2 is not None
    r = resolve_tuning("ekf", data=data_layer(_DESC, _log(flight)))
    assert r.tuning.process.velocity_step_var_m2ps2 is None
    assert r.tuning.process.accel_bias_step_var_m2ps4 == SEED_EKF.process.accel_bias_step_var_m2ps4
    assert "dropped for data:mav0/imu0/sensor.yaml" in r.provenance["process.velocity_step_var_m2ps2"]


def test_an_unknown_config_key_names_the_file(tmp_path: Path) -> None:
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[process]\naccel_noise = 1.0\n")
    with pytest.raises(ConfigError, match=r"Unknown key 'process\.accel_noise'.*bad\.toml"):
        resolve_tuning("eskf", config=cfg)


def _euroc_desc(tmp_path: Path) -> SensorDescription:
    root = tmp_path / "seq" / "mav0"
    (root / "imu0").mkdir(parents=True)
    (root / "imu0" / "sensor.yaml").write_text(
        "gyroscope_noise_density: 1.6968e-04\ngyroscope_random_walk: 1.9393e-05\n"
        "accelerometer_noise_density: 2.0e-3\naccelerometer_random_walk: 3.0e-3\n"
    )
    (root / "leica0").mkdir()
    (root / "leica0" / "sensor.yaml").write_text("comment: Position measurement from a Leica Nova MS50.\n")
    for stream in ("imu0", "leica0"):
        (root / stream / "data.csv").write_text("#timestamp [ns]\n")
    return describe_euroc(tmp_path / "seq")


def test_without_config_static_densities_are_inflated_and_a_tracker_gets_its_noise(
    flight: Log, tmp_path: Path
) -> None:
    r = resolve_tuning("eskf", data=data_layer(_euroc_desc(tmp_path), _log(flight)))
    assert r.tuning.process.accel_noise_density_mps2_per_rthz == pytest.approx(2.0e-2)
    assert r.tuning.process.gyro_noise_density_radps_per_rthz == pytest.approx(1.6968e-3)
    assert r.tuning.process.accel_bias_rw_mps3_per_rthz == 3.0e-3
    assert r.tuning.measurement.position_std_m == pytest.approx(0.003 / 3**0.5)
    p = r.provenance
    assert p["process.accel_noise_density_mps2_per_rthz"].startswith("data:")
    assert "imu0/sensor.yaml ×10" in p["process.accel_noise_density_mps2_per_rthz"]
    assert "laser tracker" in p["measurement.position_std_m"]


def test_config_beats_the_inflated_densities_and_the_tracker_noise(flight: Log, tmp_path: Path) -> None:
    cfg = tmp_path / "t.toml"
    cfg.write_text(
        "[process]\naccel_noise_density_mps2_per_rthz = 0.004\n[measurement]\nposition_std_m = 0.01\n"
    )
    r = resolve_tuning("eskf", config=cfg, data=data_layer(_euroc_desc(tmp_path), _log(flight)))
    assert r.tuning.process.accel_noise_density_mps2_per_rthz == 0.004
    assert r.tuning.measurement.position_std_m == 0.01
    assert r.provenance["measurement.position_std_m"] == f"config:{cfg}"
    assert r.tuning.process.gyro_noise_density_radps_per_rthz == pytest.approx(1.6968e-3)  # data, inflated


def test_the_tracker_noise_is_only_for_the_stream_the_replay_uses(flight: Log, tmp_path: Path) -> None:
    meta = LogMeta(source="seq", format="euroc", pose_topic="vicon0")
    log = Log(flight.imu, flight.pose, flight.truth, meta)
    r = resolve_tuning("eskf", data=data_layer(_euroc_desc(tmp_path), log))
    assert r.provenance["measurement.position_std_m"] == "default:eskf"


_MS50 = "Position measurement from a Leica Nova MS50."


def test_without_config_an_arrival_stamped_tracker_gets_the_period_stamp_jitter_and_says_why(
    flight: Log, tmp_path: Path
) -> None:
    log = load(leica_folder(flight, tmp_path / "seq", list(ARRIVAL_PERIODS_MS) * 40, _MS50))
    r = resolve_tuning("eskf", data=data_layer(describe_log(log), log))
    assert r.tuning.measurement.stamp_jitter_s == pytest.approx(0.050 / math.sqrt(12.0))
    assert r.tuning.measurement.position_std_m == pytest.approx(0.003 / math.sqrt(3.0))
    source = r.provenance["measurement.stamp_jitter_s"]
    assert source.startswith("data:") and "leica0/sensor.yaml" in source and "σ_t = T/√12" in source


def test_a_log_without_a_tracker_class_keeps_the_filter_defaults(flight: Log, tmp_path: Path) -> None:
    log = load(leica_folder(flight, tmp_path / "seq", list(ARRIVAL_PERIODS_MS) * 40, None))
    r = resolve_tuning("eskf", data=data_layer(describe_log(log), log))
    assert r.tuning.measurement == default_tuning("eskf").measurement
    assert r.provenance["measurement.stamp_jitter_s"] == "default:eskf"
    assert r.provenance["measurement.position_std_m"] == "default:eskf"


def test_config_beats_the_tracker_stamp_jitter(flight: Log, tmp_path: Path) -> None:
    log = load(leica_folder(flight, tmp_path / "seq", list(ARRIVAL_PERIODS_MS) * 40, _MS50))
    cfg = tmp_path / "t.toml"
    cfg.write_text("[measurement]\nstamp_jitter_s = 0.0\n")
    r = resolve_tuning("eskf", config=cfg, data=data_layer(describe_log(log), log))
    assert r.tuning.measurement.stamp_jitter_s == 0.0
    assert r.provenance["measurement.stamp_jitter_s"] == f"config:{cfg}"
