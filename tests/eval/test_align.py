"""Alignments recover the transforms they were built from, and refuse degenerate input."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from estwork.errors import DataError
from estwork.eval.align import Alignment, AlignmentTransform, align, posyaw_alignment, umeyama_alignment


def _points(n: int, seed: int) -> np.ndarray:
    return np.cumsum(np.random.default_rng(seed).normal(0, 0.2, (n, 3)), axis=0)


def test_sim3_alignment_recovers_rotation_translation_and_scale() -> None:
    p_est = _points(200, 1)
    R = Rotation.from_rotvec([0.3, 0.2, -0.1]).as_matrix()
    p_true = 1.7 * p_est @ R.T + np.array([0.5, 0.0, -1.0])
    T = align(p_est, p_true, Alignment.SIM3)
    np.testing.assert_allclose(T.R, R, atol=1e-10)
    np.testing.assert_allclose(T.t, [0.5, 0.0, -1.0], atol=1e-10)
    assert T.s == pytest.approx(1.7, rel=1e-12)
    np.testing.assert_allclose(T.apply(p_est), p_true, atol=1e-10)


def test_se3_alignment_recovers_a_rigid_transform_with_unit_scale() -> None:
    p_est = _points(100, 2)
    R = Rotation.from_rotvec([-1.0, 0.4, 2.0]).as_matrix()
    p_true = p_est @ R.T + np.array([3.0, -2.0, 1.0])
    T = align(p_est, p_true, "se3")
    np.testing.assert_allclose(T.R, R, atol=1e-10)
    np.testing.assert_allclose(T.t, [3.0, -2.0, 1.0], atol=1e-10)
    assert T.s == 1.0


def test_se3_alignment_ignores_a_scale_difference_that_sim3_recovers() -> None:
    p_est = _points(100, 3)
    p_true = 0.5 * p_est
    assert align(p_est, p_true, Alignment.SE3).s == 1.0
    assert align(p_est, p_true, Alignment.SIM3).s == pytest.approx(0.5)


def test_posyaw_alignment_recovers_a_yaw_only_transform() -> None:
    p_est = _points(150, 4)
    R = Rotation.from_euler("z", 2.5).as_matrix()  # beyond ±π/2 to exercise atan2's quadrants
    p_true = p_est @ R.T + np.array([1.0, 2.0, -0.3])
    T = posyaw_alignment(p_est, p_true)
    np.testing.assert_allclose(T.R, R, atol=1e-10)
    np.testing.assert_allclose(T.t, [1.0, 2.0, -0.3], atol=1e-10)
    assert T.s == 1.0


def test_posyaw_alignment_keeps_gravity_when_the_truth_is_also_tilted() -> None:
    p_est = _points(150, 5)
    R = Rotation.from_euler("zyx", [0.7, 0.2, -0.1]).as_matrix()
    T = align(p_est, p_est @ R.T, Alignment.POSYAW)
    np.testing.assert_allclose(T.R[:, 2], [0.0, 0.0, 1.0], atol=1e-15)
    np.testing.assert_allclose(T.R[2, :], [0.0, 0.0, 1.0], atol=1e-15)

    # the best yaw-only fit has a smaller residual than any other yaw
    def residual(theta: float) -> float:
        Rz = Rotation.from_euler("z", theta).as_matrix()
        c_e, c_t = p_est - p_est.mean(0), p_est @ R.T - (p_est @ R.T).mean(0)
        return float(np.sum((c_t - c_e @ Rz.T) ** 2))

    best = float(np.arctan2(T.R[1, 0], T.R[0, 0]))
    assert all(residual(best) <= residual(best + d) for d in (-1e-3, 1e-3, 0.1, -0.1))


def test_no_alignment_is_the_identity() -> None:
    p = _points(10, 6)
    T = align(p, p + 1.0, Alignment.NONE)
    np.testing.assert_array_equal(T.R, np.eye(3))
    np.testing.assert_array_equal(T.t, np.zeros(3))
    np.testing.assert_array_equal(AlignmentTransform.identity().apply(p), p)


def test_alignment_rotates_attitudes_with_the_positions() -> None:
    T = AlignmentTransform(Rotation.from_euler("z", 0.5).as_matrix(), np.zeros(3), 1.0)
    q = Rotation.from_euler("x", 0.2).as_quat()[None, :]
    expected = (Rotation.from_euler("z", 0.5) * Rotation.from_euler("x", 0.2)).as_quat()
    got = T.apply_rotation(q)[0]
    assert abs(float(np.dot(got, expected))) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("kind", [Alignment.SE3, Alignment.SIM3])
def test_umeyama_refuses_collinear_points(kind: Alignment) -> None:
    line = np.outer(np.linspace(0, 1, 20), [1.0, 2.0, 3.0])
    with pytest.raises(DataError, match="collinear"):
        align(line, line + 1.0, kind)


def test_umeyama_refuses_identical_points() -> None:
    p = np.ones((10, 3))
    with pytest.raises(DataError, match="degenerate"):
        umeyama_alignment(p, p, with_scale=True)


def test_umeyama_refuses_fewer_than_three_points() -> None:
    p = _points(2, 7)
    with pytest.raises(DataError, match="at least 3"):
        umeyama_alignment(p, p)


def test_posyaw_refuses_purely_vertical_motion() -> None:
    p = np.column_stack([np.zeros(10), np.zeros(10), np.linspace(0, 1, 10)])
    with pytest.raises(DataError, match="horizontal spread"):
        posyaw_alignment(p, p)


def test_alignment_refuses_non_finite_positions() -> None:
    p = _points(10, 8)
    q = p.copy()
    q[3, 1] = np.nan
    with pytest.raises(DataError, match="non-finite"):
        align(p, q, Alignment.SE3)


def test_alignment_refuses_mismatched_shapes_and_unknown_names() -> None:
    p = _points(10, 9)
    with pytest.raises(ValueError, match="one shape"):
        align(p, p[:5], Alignment.SE3)
    with pytest.raises(ValueError, match="not a valid Alignment"):
        align(p, p, "se2")
