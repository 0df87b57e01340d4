"""``imu_orientation = "force_aligned"``: the seed model's bias along the measured force only."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from estwork.conventions import quat_to_rotmat_single
from estwork.errors import ConfigError
from estwork.filters import default_tuning, make_filter
from estwork.filters.base import ImuSample
from estwork.filters.models import force_aligned_B_floats, seed_bias_matrix, seed_F, seed_propagate
from estwork.filters.tuning import Tuning, load_tuning

G = np.array([0.0, 0.0, -9.81])
EPS = 1e-6


def _case(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=4)
    x = np.concatenate([rng.normal(size=6), rng.normal(0.0, 0.3, 3)])
    return x, quat_to_rotmat_single(q / np.linalg.norm(q)), rng.normal([0.0, 0.0, 9.8], 2.0)


@pytest.mark.parametrize("seed", range(4))
def test_the_bias_acts_along_the_measured_force_only(seed: int) -> None:
    x, R, f = _case(seed)
    dt = 0.01
    f_hat = f / np.linalg.norm(f)
    b = x[6:9]
    a_w = R @ (f - f_hat * float(f_hat @ b)) + G  # written independently of the module
    out = seed_propagate(x, R, f, dt, G, bias=True, force_aligned=True)
    np.testing.assert_allclose(out[3:6], x[3:6] + dt * a_w, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out[0:3], x[0:3] + dt * x[3:6] + 0.5 * dt * dt * a_w, rtol=0, atol=1e-12)
    side = np.cross(f_hat, np.random.default_rng(seed + 10).normal(size=3))  # a bias across the force …
    moved = x.copy()
    moved[6:9] += side
    np.testing.assert_allclose(  # … moves neither position nor velocity
        seed_propagate(moved, R, f, dt, G, bias=True, force_aligned=True)[0:6], out[0:6], rtol=0, atol=1e-12
    )
    body = seed_propagate(moved, R, f, dt, G, bias=True)[0:6]  # where the seed's model moves both
    assert not np.allclose(body, seed_propagate(x, R, f, dt, G, bias=True)[0:6], rtol=0, atol=1e-9)


@pytest.mark.parametrize("seed", range(4))
def test_its_jacobian_against_central_differences(seed: int) -> None:
    x, R, f = _case(seed)
    dt = 0.013
    num = np.zeros((9, 9))
    for i in range(9):
        d = np.zeros(9)
        d[i] = EPS
        plus = seed_propagate(x + d, R, f, dt, G, bias=True, force_aligned=True)
        minus = seed_propagate(x - d, R, f, dt, G, bias=True, force_aligned=True)
        num[:, i] = (plus - minus) / (2 * EPS)
    np.testing.assert_allclose(seed_F(9, R, dt, bias=True, f_b=f, force_aligned=True), num, atol=1e-8)
    B = seed_bias_matrix(R, f, force_aligned=True)
    np.testing.assert_allclose(np.array(force_aligned_B_floats(R.ravel().tolist(), f.tolist())), B.ravel())
    assert np.linalg.matrix_rank(B) == 1


def test_zero_force_leaves_no_bias_term_and_seed_F_needs_the_force() -> None:
    x, R, _ = _case(0)
    f = np.zeros(3)
    out = seed_propagate(x, R, f, 0.01, G, bias=True, force_aligned=True)
    np.testing.assert_allclose(out[3:6], x[3:6] + 0.01 * G)
    assert not np.any(seed_bias_matrix(R, f, force_aligned=True))
    with pytest.raises(ValueError, match="needs the specific force"):
        seed_F(9, R, 0.01, bias=True, force_aligned=True)


@pytest.mark.parametrize("name", ["ekf", "ekf-lever", "ukf"])
def test_the_filters_predict_with_the_tunings_model(name: str) -> None:
    x, R, f = _case(5)
    q = np.array([0.1, -0.2, 0.3, 0.9])
    q /= np.linalg.norm(q)
    R = quat_to_rotmat_single(q)
    for orientation in ("attitude", "force_aligned"):
        tuning = replace(default_tuning(name), imu_orientation=orientation)
        filt = make_filter(name, tuning)
        n = len(filt.state_names)
        x0 = np.concatenate([x, np.full(n - 9, 0.05)])
        filt.initialize(x0, np.eye(len(filt.cov_names)) * 1e-4, 0)
        filt.predict(ImuSample(10_000_000, np.zeros(3), f, q))
        want = seed_propagate(x0, R, f, 0.01, G, bias=True, force_aligned=orientation == "force_aligned")
        tol = 1e-8 if name == "ukf" else 1e-12  # sigma-point weights of about ±1e6 (α = 1e-3)
        np.testing.assert_allclose(filt.estimate().x[:9], want[:9], rtol=0, atol=tol, err_msg=orientation)


def test_an_unknown_orientation_kind_is_one_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "t.toml"
    path.write_text('imu_orientation = "sideways"\n')
    with pytest.raises(ConfigError, match="imu_orientation must be one of attitude, force_aligned") as err:
        load_tuning(path)
    assert str(path) in str(err.value) and "sideways" in str(err.value)
    assert Tuning().imu_orientation == "attitude"  # the seed's model unless told


@pytest.mark.parametrize("name", ["ekf", "ekf-lever", "ukf"])
def test_a_cut_step_measures_with_the_attitude_interpolated_to_the_cut(name: str) -> None:
    """The lever arm at a measurement stamp between two IMU samples turns with the interpolated
    attitude, not the later sample's (which made the likelihood jump at every IMU stamp)."""
    from estwork.conventions import quat_exp_single, quat_multiply_single
    from estwork.filters.base import Measurement

    p_bs = (0.3, -0.2, 0.1)
    tuning = replace(default_tuning(name), lever_arm_m=p_bs)
    filt = make_filter(name, tuning)
    n = len(filt.state_names)
    x0 = np.zeros(n)
    x0[n - 3 :] = p_bs if name == "ekf-lever" else x0[n - 3 :]
    filt.initialize(x0, np.eye(len(filt.cov_names)) * 1e-4, 0)
    q_a = np.array([0.0, 0.0, 0.0, 1.0])
    q_b = quat_multiply_single(q_a, quat_exp_single(np.array([0.0, 0.0, 0.4])))  # 0.4 rad about z
    f = np.array([0.0, 0.0, 9.81])
    filt.predict(ImuSample(0, np.zeros(3), f, q_a))  # the attitude input at the start
    sample = ImuSample(10_000_000, np.zeros(3), f, q_b)
    filt.predict(sample.at(2_500_000))  # a quarter of the way
    z = Measurement(2_500_000, 2_500_000, np.zeros(3))
    R_quarter = quat_to_rotmat_single(quat_exp_single(np.array([0.0, 0.0, 0.1])))
    p = filt.estimate().x[0:3]
    np.testing.assert_allclose(filt.predict_position(z), p + R_quarter @ np.array(p_bs), rtol=0, atol=1e-9)
    filt.predict(sample)  # the rest of the step: the sample's own attitude again
    p = filt.estimate().x[0:3]
    want = p + quat_to_rotmat_single(q_b) @ np.array(p_bs)
    np.testing.assert_allclose(filt.predict_position(z), want, rtol=0, atol=1e-9)
    before = filt.estimate().x.copy()
    filt.predict(sample.at(filt.t_ns))  # a cut where the filter already is changes nothing
    np.testing.assert_allclose(filt.predict_position(z), want, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(filt.estimate().x, before)


def test_a_ukf_snapshot_before_its_first_predict_restores() -> None:
    filt = make_filter("ukf", default_tuning("ukf"))
    filt.initialize(np.zeros(9), np.eye(9) * 1e-4, 0)
    snap = filt.snapshot()
    filt.predict(
        ImuSample(10_000_000, np.zeros(3), np.array([0.0, 0.0, 9.81]), np.array([0.0, 0.0, 0.0, 1.0]))
    )
    filt.restore(snap)
    assert filt.t_ns == 0 and np.array_equal(filt.estimate().x, np.zeros(9))


def test_horizon_carries_the_force_aligned_model_of_the_filterpy_adapter_example() -> None:
    from estwork.filters.adapter import seed_ekf_adapter
    from estwork.replay import replay
    from estwork.sim.kinematic import SyntheticSpec, synthetic_log

    log = synthetic_log(SyntheticSpec(duration_s=3.0, omega_radps=2.0, radius_m=1.5), seed=4)
    tuning = replace(
        default_tuning("ekf"), imu_orientation="force_aligned"
    )  # no lever arm: the adapter has none
    ref = replay(log, make_filter("ekf", tuning), "horizon", tuning, init="truth").states
    est = replay(log, seed_ekf_adapter(tuning), "horizon", tuning, init="truth").states
    cols = ["px", "py", "pz", "vx", "vy", "vz"]
    np.testing.assert_allclose(est[cols].to_numpy(), ref[cols].to_numpy(), rtol=0, atol=1e-9)
