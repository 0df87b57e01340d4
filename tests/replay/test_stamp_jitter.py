"""Pose stamp jitter: per-measurement position variances from the sensor's own track."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from estwork.errors import ConfigError
from estwork.fast.sweep import can_batch
from estwork.filters import default_tuning
from estwork.filters.base import Measurement
from estwork.filters.common import measurement_R
from estwork.filters.tuning import MeasurementTuning, Tuning, load_tuning
from estwork.io import Log
from estwork.replay import replay
from estwork.replay.inputs import STAMP_VELOCITY_BASELINE_S, stamp_variances
from estwork.sim.kinematic import SyntheticSpec, synthetic_log

TOL = 1e-9


@pytest.fixture(scope="module")
def fast_circle() -> Log:
    """8 s of a 2 m/s circle, poses 2 mm noisy."""
    spec = SyntheticSpec(
        duration_s=8.0, imu_rate_hz=100.0, radius_m=2.0, omega_radps=1.0, pose_noise_std_m=0.002
    )
    return synthetic_log(spec, seed=11)


def _tuning(name: str, log: Log, jitter_s: float) -> Tuning:
    tuning = default_tuning(name).with_lever_arm(log.meta.p_bs or (0.0, 0.0, 0.0))
    return replace(
        tuning,
        measurement=MeasurementTuning(
            position_std_m=0.002, use_message_covariance=False, stamp_jitter_s=jitter_s
        ),
    )


def test_stamp_variances_take_each_sensors_velocity_over_the_baseline() -> None:
    # two sensors interleaved and out of stamp order; sensor 1's second shares its first's stamp
    ms = 1_000_000
    t_ns = np.array([0, 7, 100 * ms, 40 * ms, 250 * ms, 7, 300 * ms, 520 * ms], dtype=np.int64)
    sensor = np.array([0, 1, 0, 1, 0, 1, 0, 1], dtype=np.int64)
    rng = np.random.default_rng(2)
    p = rng.normal(0.0, 1.0, (8, 3))
    sigma_t = 0.01
    got = stamp_variances(t_ns, p, sensor, sigma_t)
    # brute force: from the previous of the same sensor, i, and the latest at least the
    # baseline older than i, else the sensor's first; never from k itself
    expected = np.zeros((8, 3))
    base_ns = STAMP_VELOCITY_BASELINE_S * 1e9
    for k in range(8):
        mine = sorted((j for j in range(8) if sensor[j] == sensor[k]), key=lambda i: (t_ns[i], i))
        at = mine.index(k)
        if at == 0:
            continue
        i = mine[at - 1]
        older = [j for j in mine[:at] if t_ns[j] <= t_ns[i] - base_ns]
        j = older[-1] if older else mine[0]
        if t_ns[i] > t_ns[j]:
            expected[k] = (sigma_t * (p[i] - p[j]) / ((t_ns[i] - t_ns[j]) * 1e-9)) ** 2
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=0.0)
    # by hand: sensor 0 at 300 ms (row 6): i = its 250 ms, j = its 0 ms (>= 0.2 s before i)
    np.testing.assert_allclose(got[6], (sigma_t * (p[4] - p[0]) / 0.25) ** 2, rtol=1e-12)
    assert np.all(got[[0, 1, 3, 5]] == 0.0)  # the first two of each sensor
    np.testing.assert_array_equal(stamp_variances(t_ns, p, None, 0.0), np.zeros((8, 3)))


def test_measurement_R_adds_the_stamp_variance_to_the_position_block() -> None:
    tuning = Tuning(measurement=MeasurementTuning(position_std_m=0.01, orientation_std_rad=0.1))
    extra = np.array([1e-4, 4e-4, 0.0])
    z = Measurement(0, 0, np.zeros(3), np.array([0, 0, 0, 1.0]), None, None, extra)
    np.testing.assert_allclose(
        np.diag(measurement_R(z, tuning, with_orientation=True)), [2e-4, 5e-4, 1e-4] + [0.01] * 3
    )
    msg = np.array([1e-6, 2e-6, 3e-6, 1e-3, 1e-3, 1e-3])
    z = Measurement(0, 0, np.zeros(3), None, msg, None, extra)
    np.testing.assert_allclose(np.diag(measurement_R(z, tuning, with_orientation=False)), msg[:3] + extra)


@pytest.mark.parametrize(("name", "strategy"), [("ekf", "naive"), ("eskf", "reprocess")])
def test_fast_backend_equals_filterpy_with_a_stamp_jitter(fast_circle: Log, name: str, strategy: str) -> None:
    options = {"horizon_s": 0.5} if strategy == "reprocess" else {}
    tuning = _tuning(name, fast_circle, 0.02)
    ref = replay(
        fast_circle, name, strategy, tuning, init="truth", strategy_options=options, backend="filterpy"
    )
    fast = replay(fast_circle, name, strategy, tuning, init="truth", strategy_options=options, backend="fast")
    for what in ("states", "innovations"):
        a, b = getattr(fast, what), getattr(ref, what)
        assert list(a.columns) == list(b.columns)
        np.testing.assert_allclose(a.to_numpy(float), b.to_numpy(float), rtol=TOL, atol=TOL, err_msg=what)
    plain = replay(
        fast_circle, name, strategy, _tuning(name, fast_circle, 0.0), init="truth", strategy_options=options
    )
    # the jitter is in S: 2 m/s × 20 ms = 40 mm of extra std on a 2 mm sensor
    sd_jitter = np.sqrt(ref.innovations["var_nu_0"].to_numpy()[1:])
    sd_plain = np.sqrt(plain.innovations["var_nu_0"].to_numpy()[1:])
    assert np.median(sd_jitter) > 5.0 * np.median(sd_plain)


def test_tunings_with_a_stamp_jitter_are_not_batched(fast_circle: Log) -> None:
    assert can_batch("ekf", "naive", [_tuning("ekf", fast_circle, 0.0), _tuning("ekf", fast_circle, 0.0)])
    assert not can_batch(
        "ekf", "naive", [_tuning("ekf", fast_circle, 0.01), _tuning("ekf", fast_circle, 0.02)]
    )


def test_a_negative_stamp_jitter_is_one_clear_line(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("[measurement]\nstamp_jitter_s = -0.01\n")
    with pytest.raises(ConfigError, match="stamp_jitter_s") as err:
        load_tuning(path)
    assert "\n" not in str(err.value)
    assert math.isclose(MeasurementTuning(stamp_jitter_s=0.005).stamp_jitter_s, 0.005)
