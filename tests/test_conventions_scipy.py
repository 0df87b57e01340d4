"""The numpy batch helpers of estwork.conventions give SciPy's ``Rotation`` floats, bit for bit.

Each helper is compared by its bytes (signs of zeros included) with the SciPy expression it
stands for, on quaternions of any norm and sign, ties on ``w = 0``, angles below and above
the small-angle branch (1e-3 rad), near π and beyond, single samples and broadcasts.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from estwork.conventions import (
    canonical_quat_batch,
    quat_exp_batch,
    quat_log_batch,
    quat_multiply_batch,
    quat_to_rotmat_batch,
    relative_rotvec_batch,
    rotate_batch,
    rpy_to_quat_batch,
)

N = 4000


def _same_bits(a: np.ndarray, b: np.ndarray) -> None:
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape
    assert a.dtype == b.dtype == np.float64
    bad = np.flatnonzero(a.reshape(-1).view(np.uint64) != b.reshape(-1).view(np.uint64))
    assert not len(bad), (
        f"{len(bad)} of {a.size} differ, first {a.reshape(-1)[bad[0]]!r} != {b.reshape(-1)[bad[0]]!r}"
    )


def _quats(rng: np.random.Generator) -> np.ndarray:
    """Quaternions of any norm and sign, with w = 0 ties and near-identity ones."""
    q: np.ndarray = rng.normal(size=(N, 4)) * rng.choice([1e-3, 1.0, 7.0], size=(N, 1))
    q[:50, 3] = 0.0  # ties broken by x, then y, then z
    q[25:50, 0] = 0.0
    q[40:50, 1] = 0.0
    q[60:120, :3] *= 1e-5  # angles below the small-angle branch
    q[120:140, :3] = 0.0
    q[140:160] = [0.0, 0.0, 0.0, -2.0]
    return q


def _rotvecs(rng: np.random.Generator) -> np.ndarray:
    """Rotation vectors of every size: tiny, around the 1e-3 branch, near π and beyond 2π."""
    v = rng.normal(size=(N, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    angle = np.concatenate(
        [
            rng.uniform(0.0, 2e-3, N // 4),
            rng.uniform(0.0, 1e-9, N // 8),
            np.pi + rng.uniform(-1e-6, 1e-6, N // 8),
            rng.uniform(0.0, 8.0, N - N // 4 - N // 4),
        ]
    )
    v *= angle[:, None]
    v[:10] = 0.0
    v[10:20] = [1e-3, 0.0, 0.0]
    return v


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261218)


def test_product_is_scipys_composition(rng: np.random.Generator) -> None:
    a, b = _quats(rng), _quats(rng)[::-1]
    expected = canonical_quat_batch((Rotation.from_quat(a) * Rotation.from_quat(b)).as_quat())
    _same_bits(quat_multiply_batch(a, b), expected)
    for x, y in ((a[7], b), (a, b[7]), (a[7], b[9])):  # single samples broadcast
        _same_bits(
            quat_multiply_batch(x, y),
            canonical_quat_batch((Rotation.from_quat(x) * Rotation.from_quat(y)).as_quat()),
        )


@pytest.mark.parametrize("inverse", [False, True])
def test_rotation_of_vectors_is_scipys_apply(rng: np.random.Generator, inverse: bool) -> None:
    q = _quats(rng)
    v = rng.normal(size=(N, 3)) * rng.choice([0.0, 1e-8, 1.0, 50.0], size=(N, 1))
    _same_bits(rotate_batch(q, v, inverse=inverse), Rotation.from_quat(q).apply(v, inverse=inverse))
    for x, y in ((q[3], v), (q, v[3]), (q[3], v[3])):
        _same_bits(rotate_batch(x, y, inverse=inverse), Rotation.from_quat(x).apply(y, inverse=inverse))
    frozen = v.copy()
    frozen.flags.writeable = False  # pandas' copy-on-write views are read-only
    _same_bits(rotate_batch(q, frozen, inverse=inverse), Rotation.from_quat(q).apply(v, inverse=inverse))


def test_exp_is_scipys_from_rotvec(rng: np.random.Generator) -> None:
    v = _rotvecs(rng)
    _same_bits(quat_exp_batch(v), canonical_quat_batch(Rotation.from_rotvec(v).as_quat()))
    _same_bits(quat_exp_batch(v[5]), canonical_quat_batch(Rotation.from_rotvec(v[5]).as_quat()))


def test_log_matrix_and_relative_rotation_are_scipys(rng: np.random.Generator) -> None:
    q = np.concatenate([_quats(rng), Rotation.from_rotvec(_rotvecs(rng)).as_quat()])
    _same_bits(quat_log_batch(q), Rotation.from_quat(q).as_rotvec())
    _same_bits(quat_to_rotmat_batch(q), Rotation.from_quat(q).as_matrix())
    _same_bits(quat_to_rotmat_batch(q[4]), Rotation.from_quat(q[4]).as_matrix())
    rel = (Rotation.from_quat(q[:-1]).inv() * Rotation.from_quat(q[1:])).as_rotvec()
    _same_bits(relative_rotvec_batch(q[:-1], q[1:]), rel)
    _same_bits(
        relative_rotvec_batch(q[2], q[3]),
        (Rotation.from_quat(q[2]).inv() * Rotation.from_quat(q[3])).as_rotvec(),
    )


def test_roll_pitch_yaw_is_scipys_fixed_axis_euler(rng: np.random.Generator) -> None:
    rpy = rng.uniform(-7.0, 7.0, size=(N, 3))
    rpy[:20] = 0.0
    rpy[20:40, 1] = np.pi / 2
    expected = canonical_quat_batch(Rotation.from_euler("xyz", rpy).as_quat())
    _same_bits(rpy_to_quat_batch(rpy), expected)
    _same_bits(
        rpy_to_quat_batch((0.1, -0.2, 0.3)),
        canonical_quat_batch(Rotation.from_euler("xyz", [0.1, -0.2, 0.3]).as_quat()),
    )


@settings(max_examples=60)
@given(
    arrays(np.float64, (6, 4), elements=st.floats(-1e3, 1e3, allow_nan=False, allow_subnormal=False)).filter(
        lambda a: bool((np.linalg.norm(a, axis=1) > 1e-100).all())
    ),
    arrays(np.float64, (6, 3), elements=st.floats(-10.0, 10.0, allow_nan=False)),
)
def test_any_sample_gives_scipys_bits(q: np.ndarray, v: np.ndarray) -> None:
    r = Rotation.from_quat(q)
    _same_bits(quat_multiply_batch(q, q[::-1]), canonical_quat_batch((r * r[::-1]).as_quat()))
    _same_bits(rotate_batch(q, v), r.apply(v))
    _same_bits(rotate_batch(q, v, inverse=True), r.apply(v, inverse=True))
    _same_bits(quat_exp_batch(v), canonical_quat_batch(Rotation.from_rotvec(v).as_quat()))
    _same_bits(quat_log_batch(q), r.as_rotvec())
    _same_bits(relative_rotvec_batch(q[:-1], q[1:]), (r[:-1].inv() * r[1:]).as_rotvec())


@pytest.mark.parametrize(
    ("call", "words"),
    [
        (lambda: quat_multiply_batch(np.zeros(4), np.array([0.0, 0.0, 0.0, 1.0])), "zero"),
        (lambda: rotate_batch(np.array([np.nan, 0.0, 0.0, 1.0]), np.ones(3)), "NaN"),
        (lambda: rotate_batch(np.ones((3, 4)), np.ones((2, 3))), "as many rotations"),
        (lambda: quat_exp_batch(np.ones(4)), "shape (3,) or (N, 3)"),
        (lambda: quat_log_batch(np.ones((2, 3))), "shape (4,) or (N, 4)"),
    ],
)
def test_bad_input_is_a_value_error_as_in_scipy(call: object, words: str) -> None:
    with pytest.raises(ValueError, match=words.replace("(", r"\(").replace(")", r"\)")):
        call()  # type: ignore[operator]
