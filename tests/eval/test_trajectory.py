"""RMSE, ATE and RPE against hand-computed values on tiny trajectories."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from estwork.errors import DataError
from estwork.eval.align import Alignment
from estwork.eval.trajectory import (
    RpeUnit,
    ate,
    attitude_error_deg,
    attitude_rmse,
    error_stats,
    rpe,
    rpe_pairs,
    vector_rmse,
)

IDENTITY = np.tile([0.0, 0.0, 0.0, 1.0], (4, 1))


def test_vector_rmse_per_axis_and_norm_by_hand() -> None:
    e = np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 2.0], [1.0, 0.0, 0.0]])
    r = vector_rmse(e)
    assert (r.x, r.y, r.z) == pytest.approx((np.sqrt(0.5), 1.0, 1.0))
    assert r.norm == pytest.approx(np.sqrt((1 + 4 + 4 + 1) / 4))
    assert r.as_dict("position", "m") == {
        "position_rmse_m": r.norm,
        "position_rmse_xyz_m": [r.x, r.y, r.z],
    }


def test_error_stats_by_hand_refuses_empty_and_propagates_divergence() -> None:
    s = error_stats(np.array([3.0, 4.0, 0.0, 1.0]))
    assert (s.rmse, s.mean, s.median, s.max, s.count) == pytest.approx((np.sqrt(6.5), 2.0, 2.0, 4.0, 4))
    with pytest.raises(DataError, match="No error samples"):
        error_stats(np.array([]))
    assert error_stats(np.array([1.0, np.inf])).rmse == np.inf


def test_attitude_error_is_the_angle_of_the_relative_rotation() -> None:
    q_true = Rotation.from_euler("z", [[0.0], [1.0], [2.0], [3.0]]).as_quat()
    q_est = (Rotation.from_quat(q_true) * Rotation.from_euler("x", [[0.1], [-0.2], [0.3], [0.0]])).as_quat()
    q_est[1] *= -1.0  # sign of a quaternion does not matter
    expected_deg = np.degrees([0.1, 0.2, 0.3, 0.0])
    np.testing.assert_allclose(attitude_error_deg(q_est, q_true), expected_deg, atol=1e-12)
    r = attitude_rmse(q_est, q_true)
    assert r.x == pytest.approx(np.degrees(np.sqrt((0.01 + 0.04 + 0.09) / 4)))
    assert r.y == pytest.approx(0.0, abs=1e-12) and r.z == pytest.approx(0.0, abs=1e-12)


def test_ate_without_alignment_is_the_raw_position_rmse() -> None:
    p_true = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 1]])
    p_est = p_true + np.array([[0.0, 0, 0.1], [0.2, 0, 0], [0, 0, 0], [0, -0.1, 0]])
    r = ate(p_est, p_true, Alignment.NONE)
    assert r.stats.rmse == pytest.approx(np.sqrt((0.01 + 0.04 + 0.01) / 4))
    assert r.stats.max == pytest.approx(0.2)
    assert r.stats.median == pytest.approx(0.1)
    assert r.as_dict()["ate_none_rmse_m"] == r.stats.rmse


@pytest.mark.parametrize("kind", ["se3", "posyaw", "sim3"])
def test_ate_vanishes_for_an_estimate_that_differs_only_by_its_alignment(kind: str) -> None:
    p_true = np.cumsum(np.random.default_rng(1).normal(0, 0.3, (50, 3)), axis=0)
    R = Rotation.from_euler("z", 0.8).as_matrix()
    scale = 2.0 if kind == "sim3" else 1.0
    p_est = (p_true - [1.0, 2.0, 3.0]) @ R / scale
    r = ate(p_est, p_true, kind)
    assert r.stats.rmse == pytest.approx(0.0, abs=1e-10)
    assert ate(p_est, p_true, "none").stats.rmse > 1.0
    if kind == "sim3":
        assert r.as_dict()["ate_sim3_scale"] == pytest.approx(2.0)


def test_rpe_pairs_by_frames_metres_and_seconds_by_hand() -> None:
    t_ns = np.arange(7, dtype=np.int64) * 100_000_000  # 10 Hz
    p = np.column_stack([[0.0, 0.5, 1.0, 1.5, 3.0, 3.2, 4.5], np.zeros(7), np.zeros(7)])
    np.testing.assert_array_equal(rpe_pairs(t_ns, p, 2, "frames"), [[0, 2], [2, 4], [4, 6]])
    np.testing.assert_array_equal(rpe_pairs(t_ns, p, 5, "frames", all_pairs=True), [[0, 5], [1, 6]])
    np.testing.assert_array_equal(rpe_pairs(t_ns, p, 1.0, RpeUnit.METERS), [[0, 2], [2, 4], [4, 6]])
    np.testing.assert_array_equal(rpe_pairs(t_ns, p, 0.3, "s"), [[0, 3], [3, 6]])
    np.testing.assert_array_equal(rpe_pairs(t_ns, p, 0.5, "s", all_pairs=True), [[0, 5], [1, 6]])
    with pytest.raises(DataError, match="exceeds the trajectory"):
        rpe_pairs(t_ns, p, 10.0, "m")
    with pytest.raises(ValueError, match="positive"):
        rpe_pairs(t_ns, p, 1.5, "frames")


def test_rpe_of_a_constant_offset_is_zero_and_of_a_drift_is_its_rate() -> None:
    t_ns = np.arange(4, dtype=np.int64) * 1_000_000_000
    p_true = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]])
    offset = rpe(t_ns, p_true + 5.0, IDENTITY, p_true, IDENTITY, delta=1, unit="frames")
    assert offset.translation.max == pytest.approx(0.0)
    drift = p_true * np.array([1.1, 1.0, 1.0])  # 10 % scale error along the path
    r = rpe(t_ns, drift, IDENTITY, p_true, IDENTITY, delta=1.0, unit="s")
    np.testing.assert_allclose(r.translation_error_m, [0.1, 0.1, 0.1])
    np.testing.assert_allclose(r.rotation_error_deg, 0.0, atol=1e-12)
    assert r.as_dict()["rpe_1s_trans_rmse_m"] == pytest.approx(0.1)


def test_rpe_of_a_yaw_rate_error_by_hand() -> None:
    t_ns = np.arange(3, dtype=np.int64) * 1_000_000_000
    p = np.zeros((3, 3))
    p[:, 0] = [0.0, 1.0, 2.0]
    q_true = IDENTITY[:3]
    q_est = Rotation.from_euler("z", np.radians([[0.0], [2.0], [4.0]])).as_quat()
    r = rpe(t_ns, p, q_est, p, q_true, delta=1, unit="frames")
    np.testing.assert_allclose(r.rotation_error_deg, [2.0, 2.0], atol=1e-12)
    # pair (0, 1) starts unrotated; pair (1, 2) sees the 1 m step from a frame yawed 2° off
    np.testing.assert_allclose(r.translation_error_m, [0.0, 2 * np.sin(np.radians(1.0))], atol=1e-12)


def test_attitude_error_of_a_zero_or_non_finite_quaternion_is_nan_and_leaves_the_others() -> None:
    from estwork.eval.trajectory import attitude_error_rotvec

    good = np.array([[0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0998, 0.995]])
    truth = np.array([[0.0, 0.0, 0.0, 1.0]] * 4)
    q = np.vstack([good[:1], [[0.0, 0.0, 0.0, 0.0]], [[np.nan, 0.0, 0.0, 1.0]], good[1:]])
    err = attitude_error_rotvec(q, truth)
    assert np.isnan(err[1:3]).all()
    np.testing.assert_allclose(err[[0, 3]], attitude_error_rotvec(good, truth[:2]), atol=1e-15)
