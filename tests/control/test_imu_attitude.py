"""The attitude loop's IMU prefilter and the gain files."""

from __future__ import annotations

import numpy as np
import pytest

from estwork.control.gain_files import SHIPPED_GAINS, load_gains
from estwork.control.imu_attitude import ImuAttitude, ImuAttitudeParams
from estwork.conventions import quat_conjugate_single, quat_exp_single, quat_log_single, quat_multiply_single
from estwork.errors import ConfigError


def _angle(q_a: np.ndarray, q_b: np.ndarray) -> float:
    return float(np.linalg.norm(quat_log_single(quat_multiply_single(quat_conjugate_single(q_a), q_b))))


def test_zero_attitude_gain_passes_the_ahrs_and_gyro_through() -> None:
    f = ImuAttitude(ImuAttitudeParams())
    q = quat_exp_single(np.array([0.1, -0.2, 0.3]))
    f.update(np.array([0.01, 0.02, 0.03]), q, 0.01)
    f.update(np.array([0.04, 0.05, 0.06]), q, 0.01)
    np.testing.assert_array_equal(f.q_wb, q)
    np.testing.assert_array_equal(f.omega_b, [0.04, 0.05, 0.06])


def test_filter_learns_the_gyro_offset_and_smooths_the_ahrs_noise() -> None:
    rng = np.random.default_rng(3)
    dt, n = 0.01, 6000
    omega_true = np.array([0.0, 0.0, 0.1])  # a steady yaw rotation
    offset = np.array([-0.02, 0.008, -0.01])
    f = ImuAttitude(ImuAttitudeParams(attitude_gain_per_s=1.0, bias_gain_per_s2=0.25))
    q = np.array([0.0, 0.0, 0.0, 1.0])
    raw, filt = [], []
    for _ in range(n):
        q = quat_multiply_single(q, quat_exp_single(omega_true * dt))
        q_ahrs = quat_multiply_single(q, quat_exp_single(rng.normal(0.0, 0.004, 3)))
        f.update(omega_true + offset + rng.normal(0.0, 0.0034, 3), q_ahrs, dt)
        raw.append(_angle(q, q_ahrs))
        filt.append(_angle(q, f.q_wb))
    np.testing.assert_allclose(f.b_g, offset, atol=2e-3)
    assert np.sqrt(np.mean(np.square(filt[-2000:]))) < 0.3 * np.sqrt(np.mean(np.square(raw[-2000:])))
    np.testing.assert_allclose(f.omega_b, omega_true, atol=0.015)


def test_rate_low_pass_follows_a_step_with_its_time_constant() -> None:
    f = ImuAttitude(ImuAttitudeParams(rate_cutoff_hz=1.0 / (2 * np.pi)))  # τ = 1 s
    q = np.array([0.0, 0.0, 0.0, 1.0])
    f.update(np.zeros(3), q, 0.01)
    for _ in range(100):
        f.update(np.array([1.0, 0.0, 0.0]), q, 0.01)
    assert f.omega_b[0] == pytest.approx(1 - np.exp(-1.0), rel=1e-9)


def test_negative_gains_are_refused() -> None:
    with pytest.raises(ValueError, match="attitude_gain_per_s"):
        ImuAttitudeParams(attitude_gain_per_s=-1.0)


def test_every_shipped_gain_file_loads() -> None:
    for name in SHIPPED_GAINS:
        g = load_gains(name)
        assert g.controller.kind == "backstepping"
    assert load_gains("seed").imu_attitude.attitude_gain_per_s == 0.0


def test_unknown_gain_key_is_named(tmp_path: object) -> None:
    from pathlib import Path

    path = Path(str(tmp_path)) / "g.toml"
    path.write_text("[controller]\nc_q = 1.0\n")
    with pytest.raises(ConfigError, match=r"controller\.c_q"):
        load_gains(path)
    with pytest.raises(ConfigError, match="neither a shipped"):
        load_gains(Path(str(tmp_path)) / "missing.toml")


def test_position_input_filter_passes_through_when_off_and_lags_a_step_when_on() -> None:
    from estwork.control.input_filter import PositionInputFilter, PositionInputParams

    off = PositionInputFilter(PositionInputParams())
    p, v = off.update(np.array([1.0, 2.0, 3.0]), np.array([0.1, 0.2, 0.3]), 0.01)
    np.testing.assert_array_equal(p, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(v, [0.1, 0.2, 0.3])
    on = PositionInputFilter(PositionInputParams(cutoff_hz=1.0))
    on.update(np.zeros(3), np.zeros(3), 0.01)  # settled at zero
    a = 1.0 - np.exp(-2.0 * np.pi * 0.01)
    p1, _ = on.update(np.ones(3), np.ones(3), 0.01)
    np.testing.assert_allclose(p1, a * a)  # two sections: the first step moves by a²
    for _ in range(1000):
        p1, v1 = on.update(np.ones(3), np.ones(3), 0.01)
    np.testing.assert_allclose(np.concatenate([p1, v1]), 1.0, atol=1e-9)
    with pytest.raises(ValueError, match="cutoff_hz"):
        PositionInputParams(cutoff_hz=float("nan"))
