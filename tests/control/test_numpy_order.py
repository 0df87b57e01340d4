"""The compiled rounding helpers against numpy (OpenBLAS products, libm pow, np.clip), to roundoff."""

from __future__ import annotations

import math

import numpy as np

from estwork.control import numpy_order as no
from estwork.conventions import (
    quat_conjugate_single,
    quat_exp_single,
    quat_log_single,
    quat_multiply_single,
    quat_to_rotmat_single,
)

RNG = np.random.default_rng(21)

ROUNDOFF = 1e-12
"""Tolerance of one compiled step against numpy (a few ulp of unit-sized values)."""


def _rotation() -> np.ndarray:
    q = RNG.normal(size=4)
    return quat_to_rotmat_single(q / np.linalg.norm(q))


def test_small_products_round_as_numpy() -> None:
    pinv = RNG.normal(size=(6, 4))
    for _ in range(2000):
        a, b = _rotation(), _rotation()
        x = RNG.normal(size=3)
        c = np.empty((3, 3))
        no.matmul3_into(a, b, c, False)
        np.testing.assert_allclose(c, a @ b, rtol=ROUNDOFF, atol=ROUNDOFF)
        no.matmul3_into(a, b, c, True)
        np.testing.assert_allclose(c, a.T @ b, rtol=ROUNDOFF, atol=ROUNDOFF)
        m = a @ b  # a C-ordered product, as the controller multiplies it on
        x0, x1, x2 = x.tolist()
        np.testing.assert_allclose(
            [no.matvec3(m, x0, x1, x2, i) for i in range(3)], m @ x, rtol=ROUNDOFF, atol=ROUNDOFF
        )
        np.testing.assert_allclose(
            [no.matvec3_t(a, x0, x1, x2, i) for i in range(3)], a.T @ x, rtol=ROUNDOFF, atol=ROUNDOFF
        )
        v = RNG.normal(size=4)
        np.testing.assert_allclose(
            [no.matvec4(pinv, v, i) for i in range(6)], pinv @ v, rtol=ROUNDOFF, atol=ROUNDOFF
        )
        assert math.isclose(no.dot(x, x), x @ x, rel_tol=ROUNDOFF)
        assert math.isclose(no.dot(v, v), v.dot(v), rel_tol=ROUNDOFF)


def test_pow_and_clip_follow_numpy() -> None:
    x = np.concatenate([RNG.normal(size=5000), RNG.normal(size=5000) * 1e-3])
    squares = np.array([no.libm_pow(float(v), 2.0) for v in x])
    np.testing.assert_allclose(squares, np.array([v**2 for v in x]), rtol=ROUNDOFF, atol=ROUNDOFF)
    for v in (-0.0, 0.0, -1.5, 0.3, 2.0, np.nan, np.inf, -np.inf):
        got, want = no.clip(v, 0.0, 1.0), float(np.clip(v, 0.0, 1.0))
        assert (np.isnan(got) and np.isnan(want)) or (
            got == want and np.copysign(1, got) == np.copysign(1, want)
        )


def test_quaternion_helpers_equal_the_conventions() -> None:
    out4, out3 = np.empty(4), np.empty(3)
    for k in range(3000):
        scale = (1e-10, 1e-3, 1.0, 5.0)[k % 4]
        a, b = quat_exp_single(RNG.normal(size=3)), quat_exp_single(RNG.normal(size=3) * scale)
        no.qmul_into(a, b, out4)
        np.testing.assert_allclose(out4, quat_multiply_single(a, b), rtol=ROUNDOFF, atol=ROUNDOFF)
        no.qconj_into(-a if k % 2 else a, out4)
        np.testing.assert_allclose(
            out4, quat_conjugate_single(-a if k % 2 else a), rtol=ROUNDOFF, atol=ROUNDOFF
        )
        phi = RNG.normal(size=3) * scale
        no.qexp_into(phi, out4)
        np.testing.assert_allclose(out4, quat_exp_single(phi), rtol=ROUNDOFF, atol=ROUNDOFF)
        no.qlog_into(-b if k % 3 else b, out3)
        np.testing.assert_allclose(out3, quat_log_single(-b if k % 3 else b), rtol=ROUNDOFF, atol=ROUNDOFF)
