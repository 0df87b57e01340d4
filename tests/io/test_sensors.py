"""EuRoC sensor.yaml: IMU noise and T_BS, and the clear line a bad file gives."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from estwork.errors import DataError, DataWarning
from estwork.io import Log, load, save
from estwork.io.sensors import (
    CLOCK_PERIOD_SPREAD_S,
    STATIC_NOISE_INFLATION,
    arrival_stamp_jitter,
    describe_euroc,
    describe_log,
    format_description,
    read_imu_noise,
)
from tests.conftest import ARRIVAL_PERIODS_MS, leica_folder, period_stamps

_IMU_YAML = """%YAML:1.0
sensor_type: imu
T_BS:
  cols: 4
  rows: 4
  data: [1.0, 0.0, 0.0, 0.0,
         0.0, 1.0, 0.0, 0.0,
         0.0, 0.0, 1.0, 0.0,
         0.0, 0.0, 0.0, 1.0]
rate_hz: 200
gyroscope_noise_density: 1.6968e-04     # [ rad / s / sqrt(Hz) ]
gyroscope_random_walk: 1.9393e-05       # [ rad / s^2 / sqrt(Hz) ]
accelerometer_noise_density: 2.0000e-3  # [ m / s^2 / sqrt(Hz) ]
accelerometer_random_walk: 3.0000e-3    # [ m / s^3 / sqrt(Hz) ]
"""

_LEICA_YAML = """sensor_type: position
T_BS:
  cols: 4
  rows: 4
  data: [1.0, 0.0, 0.0,  7.48903e-02,
         0.0, 1.0, 0.0, -1.84772e-02,
         0.0, 0.0, 1.0, -1.20209e-01,
         0.0, 0.0, 0.0,  1.0]
"""


def _folder(tmp_path: Path, imu_yaml: str) -> Path:
    root = tmp_path / "seq" / "mav0"
    for stream, text in (("imu0", imu_yaml), ("leica0", _LEICA_YAML)):
        (root / stream).mkdir(parents=True)
        (root / stream / "sensor.yaml").write_text(text)
        (root / stream / "data.csv").write_text("#timestamp [ns]\n")
    return tmp_path / "seq"


def test_euroc_sensor_yaml_gives_imu_densities_random_walks_and_the_leica_lever_arm(tmp_path: Path) -> None:
    desc = describe_euroc(_folder(tmp_path, _IMU_YAML))
    assert desc.imu is not None
    assert desc.imu.values == {
        "gyro_noise_density_radps_per_rthz": 1.6968e-4,
        "gyro_bias_rw_radps2_per_rthz": 1.9393e-5,
        "accel_noise_density_mps2_per_rthz": 2.0e-3,
        "accel_bias_rw_mps3_per_rthz": 3.0e-3,
    }
    assert desc.imu.rate_hz == 200.0
    assert desc.frames["leica0"].p_bs == pytest.approx((0.0748903, -0.0184772, -0.120209))
    text = format_description(desc)
    assert "accel_noise_density_mps2_per_rthz = 0.002" in text
    assert "leica0: p_bs [0.0748903, -0.0184772, -0.120209]" in text


def test_sensor_yaml_with_missing_keys_warns_naming_them_and_keeps_the_others(tmp_path: Path) -> None:
    text = _IMU_YAML.replace("gyroscope_random_walk: 1.9393e-05", "")
    path = _folder(tmp_path, text) / "mav0" / "imu0" / "sensor.yaml"
    with pytest.warns(DataWarning, match="no gyroscope_random_walk"):
        noise = read_imu_noise(path)
    assert noise is not None
    assert "gyro_bias_rw_radps2_per_rthz" not in noise.values
    assert noise.values["accel_noise_density_mps2_per_rthz"] == 2.0e-3


@pytest.mark.parametrize("bad", ["-2.0e-3", "0", "abc"])
def test_sensor_yaml_with_a_bad_value_is_one_clear_error(tmp_path: Path, bad: str) -> None:
    text = _IMU_YAML.replace("accelerometer_noise_density: 2.0000e-3", f"accelerometer_noise_density: {bad}")
    path = _folder(tmp_path, text)
    with pytest.raises(DataError, match="accelerometer_noise_density must be a positive number") as info:
        describe_euroc(path)
    assert "\n" not in str(info.value)


def test_a_sensor_yaml_without_noise_keys_gives_no_imu_noise(tmp_path: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        desc = describe_euroc(_folder(tmp_path, "sensor_type: imu\n"))
    assert desc.imu is None
    assert "leica0" in desc.frames


def _imu_with_variances(flight: Log, var_w: float, var_a: float) -> Log:
    imu = flight.imu.copy()
    for c in ("var_wx", "var_wy", "var_wz"):
        imu[c] = var_w
    for c in ("var_ax", "var_ay", "var_az"):
        imu[c] = var_a
    return Log(imu, flight.pose, flight.truth, flight.meta)


def test_imu_message_covariances_round_trip_through_a_bag_and_become_densities(
    flight: Log, tmp_path: Path
) -> None:
    dt_s = float(np.median(np.diff(flight.imu.index.to_numpy()))) * 1e-9
    bag = save(_imu_with_variances(flight, 0.0034**2, 0.04**2), tmp_path / "cov.bag", format="ros1")
    log = load(bag)
    assert np.allclose(log.imu["var_ax"], 0.04**2)
    desc = describe_log(log)
    assert desc.imu is not None
    assert desc.imu.values["accel_noise_density_mps2_per_rthz"] == pytest.approx(0.04 * math.sqrt(dt_s))
    assert desc.imu.values["gyro_noise_density_radps_per_rthz"] == pytest.approx(0.0034 * math.sqrt(dt_s))
    assert "REP 145" in desc.imu.source


@pytest.mark.parametrize("marker", [-1.0, 0.0])
def test_imu_covariances_not_given_or_unknown_give_no_noise(
    flight: Log, tmp_path: Path, marker: float
) -> None:
    # REP 145: element 0 = -1 is "not given"; all zeros is "unknown"
    log = _imu_with_variances(flight, marker, marker)
    if marker == -1.0:
        log.imu[["var_wy", "var_wz", "var_ay", "var_az"]] = 0.0
    back = load(save(log, tmp_path / "none.bag", format="ros1"))
    assert not any(c.startswith("var_") for c in back.imu.columns)
    assert describe_log(back).imu is None


def test_negative_imu_covariances_are_one_clear_error(flight: Log, tmp_path: Path) -> None:
    bag = save(_imu_with_variances(flight, 1e-5, -1e-3), tmp_path / "neg.bag", format="ros1")
    with pytest.raises(DataError, match="linear_acceleration_covariance has a negative") as info:
        load(bag, cache=False)
    assert "\n" not in str(info.value)


def test_static_sensor_yaml_densities_reach_the_filter_inflated_and_the_random_walks_as_given(
    tmp_path: Path,
) -> None:
    desc = describe_euroc(_folder(tmp_path, _IMU_YAML))
    assert desc.imu is not None
    used = desc.imu.for_filter()
    assert used["accel_noise_density_mps2_per_rthz"][0] == pytest.approx(2.0e-3 * STATIC_NOISE_INFLATION)
    assert used["gyro_noise_density_radps_per_rthz"][0] == pytest.approx(1.6968e-4 * STATIC_NOISE_INFLATION)
    assert used["accel_bias_rw_mps3_per_rthz"][0] == 3.0e-3
    assert used["gyro_bias_rw_radps2_per_rthz"][0] == 1.9393e-5
    assert "×10 (static density inflated for vibration)" in used["accel_noise_density_mps2_per_rthz"][1]
    assert "×" not in used["accel_bias_rw_mps3_per_rthz"][1]
    assert "white-noise densities ×10" in format_description(desc)


def test_imu_message_covariances_reach_the_filter_as_given(flight: Log, tmp_path: Path) -> None:
    bag = save(_imu_with_variances(flight, 0.0034**2, 0.04**2), tmp_path / "cov.bag", format="ros1")
    desc = describe_log(load(bag))
    assert desc.imu is not None
    used = desc.imu.for_filter()
    assert {k: v for k, (v, _) in used.items()} == desc.imu.values


def test_a_pose_stream_whose_sensor_yaml_names_a_laser_tracker_gets_the_tracker_noise(tmp_path: Path) -> None:
    folder = _folder(tmp_path, _IMU_YAML)
    yaml = folder / "mav0" / "leica0" / "sensor.yaml"
    yaml.write_text("comment: Position measurement from a Leica Nova MS50.\n" + _LEICA_YAML)
    desc = describe_euroc(folder)
    std_m, why = desc.tracker_std_m["leica0"]
    assert std_m == pytest.approx(0.003 / math.sqrt(3.0))
    assert str(yaml) in why and "laser tracker" in why
    assert "leica0 position std 0.00173 m" in format_description(desc)


def test_a_pose_stream_that_names_no_device_gets_no_tracker_noise(tmp_path: Path) -> None:
    desc = describe_euroc(_folder(tmp_path, _IMU_YAML))  # _LEICA_YAML has no comment
    assert desc.tracker_std_m == {}


def test_arrival_stamps_get_the_jitter_of_an_instant_uniform_over_the_median_period() -> None:
    periods = list(ARRIVAL_PERIODS_MS) * 50 + [100] * 20  # 20 missed samples: not part of the spread
    found = arrival_stamp_jitter(period_stamps(periods))
    assert found is not None
    jitter_s, period_s, spread_s = found
    assert period_s == pytest.approx(0.050)
    # a uniform error over [0, T] has variance T²/12
    assert jitter_s == pytest.approx(math.sqrt(0.050**2 / 12.0), rel=1e-12)
    assert jitter_s == pytest.approx(0.0144338, rel=1e-5)
    assert spread_s == pytest.approx(math.sqrt((0 + 0 + 3**2 + 3**2) / 4) * 1e-3, rel=1e-9)


def test_stamps_of_a_sampling_clock_give_no_stamp_jitter() -> None:
    assert arrival_stamp_jitter(period_stamps([50] * 200)) is None
    # a 30 Hz clock stamped to 1 ms: periods 33, 33, 34 ms (spread 0.47 ms) are still a clock's
    t_ns = (np.arange(300) * 1_000_000_000 // 30) // 1_000_000 * 1_000_000
    assert float(np.std(np.diff(t_ns))) * 1e-9 < CLOCK_PERIOD_SPREAD_S
    assert arrival_stamp_jitter(t_ns.astype(np.int64)) is None
    assert arrival_stamp_jitter(period_stamps([50])) is None  # too few stamps to tell


def test_an_arrival_stamped_laser_tracker_stream_gets_its_stamp_jitter_and_info_says_why(
    flight: Log, tmp_path: Path
) -> None:
    periods = list(ARRIVAL_PERIODS_MS) * 40
    log = load(
        leica_folder(flight, tmp_path / "seq", periods, "Position measurement from a Leica Nova MS50.")
    )
    assert log.meta.pose_topic == "leica0"
    desc = describe_log(log)
    jitter_s, why = desc.stamp_jitter_s["leica0"]
    assert jitter_s == pytest.approx(0.050 / math.sqrt(12.0))
    assert "leica0/sensor.yaml" in why and "stamped on arrival" in why and "T = 50.0 ms" in why
    assert "leica0 stamp jitter 14.4 ms (no stamp accuracy stated" in format_description(desc)


@pytest.mark.parametrize(
    ("periods", "comment"),
    [
        ([50] * 160, "Position measurement from a Leica Nova MS50."),  # clocked stamps
        (list(ARRIVAL_PERIODS_MS) * 40, "Vicon motion capture."),  # not a laser tracker
        (list(ARRIVAL_PERIODS_MS) * 40, None),  # names no device
    ],
    ids=["leica-clocked", "vicon", "unnamed"],
)
def test_a_clocked_or_non_tracker_stream_gets_no_stamp_jitter(
    flight: Log, tmp_path: Path, periods: list[int], comment: str | None
) -> None:
    desc = describe_log(load(leica_folder(flight, tmp_path / "seq", periods, comment)))
    assert desc.stamp_jitter_s == {}
    assert "stamp jitter" not in format_description(desc)
