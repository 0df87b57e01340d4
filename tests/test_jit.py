"""numba's CPU target started by estwork.jit: no scipy.linalg until a kernel needs BLAS."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

pytest.importorskip("numba")

_SCRIPT = textwrap.dedent(
    """
    import sys

    import numpy as np
    from numba import njit

    from estwork.jit import start_numba

    start_numba()
    import numba.np.arraymath as arraymath
    import numba.np.linalg as linalg

    assert "scipy.linalg" not in sys.modules, "the target's start imported scipy.linalg"
    assert arraymath._HAVE_BLAS
    assert arraymath.ensure_blas is linalg.ensure_blas, "numba's ensure_blas is not back"
    start_numba()  # the target is up: nothing to do

    @njit
    def add(a, b):
        return a + b

    assert add(2.0, 3.5) == 5.5
    assert "scipy.linalg" not in sys.modules

    @njit
    def product(a, b):
        return np.dot(a, b)

    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(4, 3)), rng.normal(size=(3, 5))
    np.testing.assert_allclose(product(a, b), a @ b, rtol=1e-12)
    assert "scipy.linalg.cython_blas" in sys.modules  # imported by the BLAS kernel's compile
    print("ok")
    """
)


def test_the_target_starts_without_scipy_linalg_and_blas_kernels_still_compile() -> None:
    out = subprocess.run([sys.executable, "-c", _SCRIPT], capture_output=True, text=True, check=False)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"
