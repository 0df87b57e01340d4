"""Quaternion and frame helpers, checked as properties against independent math."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from estwork.conventions import (
    G_W,
    axis_rotmat_single,
    canonical_quat_batch,
    quat_conjugate_single,
    quat_exp_batch,
    quat_exp_floats,
    quat_exp_single,
    quat_log_batch,
    quat_log_floats,
    quat_log_single,
    quat_multiply_batch,
    quat_multiply_floats,
    quat_multiply_single,
    quat_to_rotmat_batch,
    quat_to_rotmat_floats,
    quat_to_rotmat_rows,
    quat_to_rotmat_single,
    relative_rotvec_batch,
    right_jacobian,
    right_jacobian_floats,
    rotate_batch,
    rotmat_to_quat_batch,
    rpy_to_quat_batch,
    wxyz_to_xyzw,
    xyzw_to_wxyz,
)

finite = st.floats(-1.0, 1.0, allow_nan=False)
quats = arrays(np.float64, 4, elements=finite).filter(lambda q: np.linalg.norm(q) > 1e-3)
vectors = arrays(np.float64, 3, elements=st.floats(-10, 10, allow_nan=False))
any_rotvecs = arrays(np.float64, 3, elements=st.floats(-7.0, 7.0, allow_nan=False))
angles = st.floats(-7.0, 7.0, allow_nan=False)
small_rotvecs = arrays(np.float64, 3, elements=st.floats(-3.0, 3.0, allow_nan=False)).filter(
    lambda v: np.linalg.norm(v) < np.pi - 1e-3
)


def _hamilton(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product written out by hand (x, y, z, w)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ]
    )


def _same_rotation(q1: np.ndarray, q2: np.ndarray, tol: float = 1e-9) -> bool:
    return bool(min(np.abs(q1 - q2).max(), np.abs(q1 + q2).max()) < tol)


def test_gravity_points_down_in_the_z_up_world() -> None:
    np.testing.assert_array_equal(G_W, [0.0, 0.0, -9.81])


@given(quats)
def test_quaternion_to_matrix_and_back_is_the_same_rotation(q: np.ndarray) -> None:
    q = q / np.linalg.norm(q)
    back = rotmat_to_quat_batch(quat_to_rotmat_batch(q))
    assert _same_rotation(back, q)
    assert back[3] >= 0.0


@given(quats)
def test_rotation_matrix_is_orthonormal_and_proper(q: np.ndarray) -> None:
    R = quat_to_rotmat_batch(q / np.linalg.norm(q))
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert abs(np.linalg.det(R) - 1.0) < 1e-12


@given(quats, quats)
def test_product_matches_the_hamilton_formula(a: np.ndarray, b: np.ndarray) -> None:
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    assert _same_rotation(quat_multiply_batch(a, b), _hamilton(a, b))


@given(quats, vectors)
def test_rotate_is_matrix_times_vector_and_inverse_undoes_it(q: np.ndarray, v: np.ndarray) -> None:
    q = q / np.linalg.norm(q)
    v_a = rotate_batch(q, v)
    np.testing.assert_allclose(v_a, quat_to_rotmat_batch(q) @ v, atol=1e-9)
    np.testing.assert_allclose(rotate_batch(q, v_a, inverse=True), v, atol=1e-9)


@given(small_rotvecs)
def test_exp_then_log_returns_the_rotation_vector(v: np.ndarray) -> None:
    np.testing.assert_allclose(quat_log_batch(quat_exp_batch(v)), v, atol=1e-9)


@given(small_rotvecs)
def test_exp_agrees_with_the_closed_form(v: np.ndarray) -> None:
    angle = np.linalg.norm(v)
    axis = v / angle if angle > 0 else np.zeros(3)
    expected = np.concatenate([axis * np.sin(angle / 2), [np.cos(angle / 2)]])
    assert _same_rotation(quat_exp_batch(v), expected)


@given(quats, quats)
def test_t_ab_times_t_ba_is_identity(a: np.ndarray, b: np.ndarray) -> None:
    q_ab = a / np.linalg.norm(a)
    q_ba = q_ab * np.array([-1, -1, -1, 1])
    assert _same_rotation(quat_multiply_batch(q_ab, q_ba), np.array([0.0, 0.0, 0.0, 1.0]))
    del b


@given(quats)
def test_order_conversions_are_inverse(q: np.ndarray) -> None:
    np.testing.assert_array_equal(wxyz_to_xyzw(xyzw_to_wxyz(q)), q)
    assert xyzw_to_wxyz(q)[0] == q[3]


@settings(max_examples=50)
@given(arrays(np.float64, (5, 4), elements=finite).filter(lambda a: (np.linalg.norm(a, axis=1) > 1e-3).all()))
def test_canonical_quat_is_unit_with_non_negative_w(q: np.ndarray) -> None:
    c = canonical_quat_batch(q)
    np.testing.assert_allclose(np.linalg.norm(c, axis=1), 1.0, atol=1e-12)
    assert (c[:, 3] >= 0).all()


# ---------------------------------------------------------------- per-sample helpers = batch helpers


def _unit(q: np.ndarray) -> np.ndarray:
    out: np.ndarray = q / np.linalg.norm(q)
    return out


@given(quats, quats)
def test_per_sample_product_equals_the_batch_product_sign_included(a: np.ndarray, b: np.ndarray) -> None:
    a, b = _unit(a), _unit(b)
    one = quat_multiply_single(a, b)
    np.testing.assert_allclose(one, quat_multiply_batch(a, b), atol=1e-12)
    np.testing.assert_allclose(one, quat_multiply_batch(a[None], b[None])[0], atol=1e-12)
    assert one[3] >= 0.0


@given(any_rotvecs)
def test_per_sample_exp_equals_the_batch_exp_beyond_pi_too(v: np.ndarray) -> None:
    one = quat_exp_single(v)
    np.testing.assert_allclose(one, quat_exp_batch(v[None])[0], atol=1e-12)
    assert one[3] >= 0.0


@given(quats)
def test_per_sample_log_equals_the_batch_log(q: np.ndarray) -> None:
    q = _unit(q)
    one, batch = quat_log_single(q), quat_log_batch(q[None])[0]
    if q[3] == 0.0:  # angle π: the axis and its opposite are the same rotation
        assert min(np.abs(one - batch).max(), np.abs(one + batch).max()) < 1e-9
        return
    np.testing.assert_allclose(one, batch, atol=1e-9)
    np.testing.assert_allclose(quat_log_single(-q), one, atol=1e-12)


@given(quats)
def test_per_sample_matrix_equals_the_batch_matrix(q: np.ndarray) -> None:
    q = _unit(q)
    np.testing.assert_allclose(quat_to_rotmat_single(q), quat_to_rotmat_batch(q[None])[0], atol=1e-12)


@given(quats)
def test_per_sample_conjugate_is_the_canonical_inverse(q: np.ndarray) -> None:
    q = _unit(q)
    inv = quat_conjugate_single(q)
    assert inv[3] >= 0.0
    np.testing.assert_allclose(quat_to_rotmat_single(inv), quat_to_rotmat_single(q).T, atol=1e-12)
    assert _same_rotation(quat_multiply_single(q, inv), np.array([0.0, 0.0, 0.0, 1.0]), tol=1e-12)


@given(angles, st.sampled_from("xyz"))
def test_axis_rotation_is_exp_of_the_axis_times_the_angle(angle: float, axis: str) -> None:
    rotvec = np.zeros(3)
    rotvec["xyz".index(axis)] = angle
    np.testing.assert_allclose(
        axis_rotmat_single(axis, angle), quat_to_rotmat_batch(quat_exp_batch(rotvec)), atol=1e-12
    )


@given(arrays(np.float64, 3, elements=st.floats(-3.0, 3.0, allow_nan=False)))
def test_roll_pitch_yaw_is_yaw_after_pitch_after_roll(rpy: np.ndarray) -> None:
    q = rpy_to_quat_batch(rpy)
    expected = (
        axis_rotmat_single("z", rpy[2]) @ axis_rotmat_single("y", rpy[1]) @ axis_rotmat_single("x", rpy[0])
    )
    np.testing.assert_allclose(quat_to_rotmat_batch(q), expected, atol=1e-12)
    assert q[3] >= 0.0


@settings(max_examples=50)
@given(arrays(np.float64, (5, 4), elements=finite).filter(lambda a: (np.linalg.norm(a, axis=1) > 1e-3).all()))
def test_relative_rotation_vector_is_log_of_the_relative_quaternion(q: np.ndarray) -> None:
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    rel = relative_rotvec_batch(q[:-1], q[1:])
    for k in range(len(rel)):
        expected = quat_log_single(quat_multiply_single(quat_conjugate_single(q[k]), q[k + 1]))
        # at an angle of π, +θ and −θ are the same rotation: compare the rotations
        np.testing.assert_allclose(
            quat_to_rotmat_single(quat_exp_single(rel[k])),
            quat_to_rotmat_single(quat_exp_single(expected)),
            atol=1e-9,
        )


@given(quats, quats)
def test_plain_float_product_is_the_per_sample_product_up_to_sign(a: np.ndarray, b: np.ndarray) -> None:
    a, b = _unit(a), _unit(b)
    one = np.array(quat_multiply_floats(tuple(a.tolist()), tuple(b.tolist())))
    np.testing.assert_allclose(one, _hamilton(a, b), atol=1e-12)  # not canonicalised
    assert _same_rotation(one, quat_multiply_single(a, b), tol=1e-12)


@given(quats)
def test_plain_float_matrix_and_log_equal_the_per_sample_ones(q: np.ndarray) -> None:
    q = _unit(q)
    qf = tuple(q.tolist())
    R = np.array(quat_to_rotmat_floats(qf)).reshape(3, 3)
    np.testing.assert_allclose(R, quat_to_rotmat_single(q), atol=1e-12)
    np.testing.assert_allclose(np.array(quat_log_floats(qf)), quat_log_single(q), atol=1e-12)


def test_matrix_rows_are_the_plain_float_matrices_bit_for_bit() -> None:
    # elementwise IEEE operations in the same order: the replay's precomputed attitude input
    # must not move a filterpy state by a single bit (quaternions deliberately not unit)
    q = np.random.default_rng(3).normal(size=(500, 4))
    rows = quat_to_rotmat_rows(q)
    assert rows.shape == (500, 9)
    for row, qi in zip(rows, q, strict=True):
        assert row.tolist() == list(quat_to_rotmat_floats(tuple(qi.tolist())))


@given(any_rotvecs)
def test_plain_float_exp_equals_the_per_sample_exp(v: np.ndarray) -> None:
    one = np.array(quat_exp_floats(tuple(v.tolist())))
    np.testing.assert_allclose(one, quat_exp_single(v), atol=1e-12)
    assert one[3] >= 0.0


@settings(max_examples=50)
@given(small_rotvecs, arrays(np.float64, 3, elements=st.floats(-1.0, 1.0, allow_nan=False)))
def test_plain_float_right_jacobian_maps_a_small_increment_to_the_body_frame(
    phi: np.ndarray, d: np.ndarray
) -> None:
    J = np.array(right_jacobian_floats(tuple(phi.tolist()))).reshape(3, 3)
    np.testing.assert_allclose(J, right_jacobian(phi), atol=1e-12)
    # Exp(φ + εd) = Exp(φ) Exp(J_r(φ) εd) to second order in ε
    eps = 1e-6
    lhs = quat_exp_single(phi + eps * d)
    rhs = quat_multiply_single(quat_exp_single(phi), quat_exp_single(J @ (eps * d)))
    assert _same_rotation(lhs, rhs, tol=1e-10)
    small = np.array(right_jacobian_floats((1e-8, -2e-8, 3e-8))).reshape(3, 3)
    np.testing.assert_allclose(small, right_jacobian(np.array([1e-8, -2e-8, 3e-8])), atol=1e-15)
