"""LAPACK's Cholesky factor and inverse as numpy calls them, for the compiled sigma-point filters.

The unscented filters' weights (Merwe, α = 1e-3) are of order ±1e6, so a rounding
difference in the square root of P, or in the sums of the unscented transform,
grows by that factor.  The compiled filters therefore do what filterpy and numpy
do in the same order and through the same libraries: ``np.dot`` goes to BLAS in
both, and here ``dpotrf`` and ``dgesv`` are called as ``np.linalg.cholesky`` and
``np.linalg.inv`` call them (numba's own ``cholesky`` factors the transpose and its
``inv`` goes through ``dgetri``, which round differently).  They use numba's
bindings to scipy's LAPACK, so the functions that call them can be cached.
"""

from __future__ import annotations

from typing import Any

import numba.np.linalg as _numba_linalg
import numpy as np
from numba import types

from estwork.fast.linalg import njit_owning
from estwork.typing import FloatArray, IntArray

__all__ = ["cholesky_upper_into", "inverse_gesv_into", "pivots"]

_BINDINGS: Any = getattr(_numba_linalg, "_LAPACK")()  # noqa: B009  (numba's own LAPACK entry points: cache-safe)
_POTRF = _BINDINGS.numba_xxpotrf(types.float64)
_GESV = _BINDINGS.numba_xgesv(types.float64)
_F_INT: Any = _numba_linalg.F_INT_nptype
_KIND = ord("d")
_LOWER = ord("L")


def pivots(n: int) -> IntArray:
    """Pivot scratch of :func:`inverse_gesv_into` (LAPACK's integer type), shape (n,)."""
    out: IntArray = np.zeros(n, dtype=_F_INT)
    return out


@njit_owning
def cholesky_upper_into(A: FloatArray, scale: float, U: FloatArray, work: FloatArray) -> bool:
    """``U`` with ``Uᵀ U = scale·A``: the transpose of ``np.linalg.cholesky(scale * A)``.

    Reads the lower triangle of ``scale·A`` (LAPACK ``dpotrf('L')`` on its column-major
    copy, as numpy does).

    Args:
        A: Matrix, shape (n, n); not modified.
        scale: Factor applied first (element by element, as ``scale * A``).
        U: Out: upper triangular factor, shape (n, n).
        work: Scratch, shape (n, n).

    Returns:
        False when ``scale·A`` is not positive definite (``U`` then undefined).
    """
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            work[j, i] = scale * A[i, j]  # row j of work is column j of the column-major matrix
    info = _POTRF(_KIND, _LOWER, n, work.ctypes, n)
    if info != 0:
        return False
    for k in range(n):  # U[k, i] = L[i, k], which column-major storage keeps at work[k, i]
        for i in range(n):
            U[k, i] = work[k, i] if i >= k else 0.0
    return True


@njit_owning
def inverse_gesv_into(S: FloatArray, out: FloatArray, work: FloatArray, ipiv: IntArray) -> bool:
    """``out = S⁻¹`` as ``np.linalg.inv`` computes it (``dgesv`` against the identity).

    Args:
        S: Matrix, shape (k, k); not modified.
        out: Out: the inverse, shape (k, k).
        work: Scratch, shape (k, k).
        ipiv: Pivot scratch of :func:`pivots`, shape (k,).

    Returns:
        False when S is exactly singular (numpy's ``LinAlgError: Singular matrix``).
    """
    k = S.shape[0]
    for i in range(k):
        for j in range(k):
            work[j, i] = S[i, j]  # column-major copy
            out[i, j] = 1.0 if i == j else 0.0
    info = _GESV(_KIND, k, k, work.ctypes, k, ipiv.ctypes, out.ctypes, k)
    if info != 0:
        return False
    for i in range(k):  # out holds X column-major: transpose in place
        for j in range(i + 1, k):
            out[i, j], out[j, i] = out[j, i], out[i, j]
    return True
