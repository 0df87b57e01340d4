"""Small fixed-size linear algebra and rotation helpers for the compiled kernels.

Every function writes into arrays it is given (no allocation in the hot loop) and
mirrors the numpy helpers of :mod:`estwork.conventions` and filterpy's algebra, so that
the kernels agree with the reference to rounding.  Quaternions are x, y, z, w.

Functions that take several arrays end with :func:`hold` of all of them (see there):
without it each call of a hot helper costs atomic reference counting.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar, cast

from numba import njit

from estwork.typing import FloatArray, FloatColumns, IntArray

__all__ = [
    "cut_start",
    "hold",
    "inverse_into",
    "lu_quadratic",
    "nis_cholesky",
    "njit_borrowing",
    "njit_owning",
    "qexp_into",
    "qexp_jr_into",
    "qlog_into",
    "qmul_into",
    "rotmat_at_into",
    "rotmat_into",
    "skew_into",
    "slerp_rotmat_into",
    "slerp_rotmat_of",
]


@njit(cache=True, forceinline=True, error_model="numpy")
def hold(*refs: object) -> None:
    """Does nothing; keeps the arrays (or tuples of arrays) it is given referenced up to here.

    numba drops each array reference of a function after its last use.  When a
    function's references die at different places, LLVM's reference-count pruning cannot
    pair the increment at entry with the decrement, and every call then pays two atomic
    operations per array (about half the replay kernels' time).  Ending a function with
    ``hold`` of every array it names makes them all live to the same exits, where the
    pruning removes the pairs; the call itself compiles to nothing.
    """


_Fn = TypeVar("_Fn", bound=Callable[..., Any])
_NO_NRT: dict[str, Any] = {"_nrt": False}
_NRT: dict[str, Any] = {"_nrt": True}


def njit_borrowing(fn: _Fn) -> _Fn:
    """``njit(cache=True)`` without reference counting, for a kernel that allocates nothing.

    Every array such a kernel touches (its arguments, tuple items, views of them) belongs
    to a caller that outlives the call, so the atomic increments and decrements that
    numba's runtime would emit around each name and view are not needed; compiled
    without the runtime they are not emitted at all.  Functions inlined into it follow it.
    """
    return cast("_Fn", njit(cache=True, **_NO_NRT)(fn))


def njit_owning(fn: _Fn) -> _Fn:
    """``njit(cache=True)`` with numba's runtime set explicitly, for a kernel that allocates.

    numba compiles a callee with its caller's runtime setting unless the callee sets its
    own, so a function that allocates (the sigma-point models: ``np.dot``, ``eigh``) and is
    reached from a :func:`njit_borrowing` loop must say that it needs the runtime.
    """
    return cast("_Fn", njit(cache=True, **_NRT)(fn))


@njit(cache=True, forceinline=True, error_model="numpy")
def _rotmat_of(x: float, y: float, z: float, w: float, R: FloatArray) -> None:
    """``R = R(q)`` of the unit quaternion ``(x, y, z, w)``, R of shape (3, 3)."""
    R[0, 0] = 1 - 2 * (y * y + z * z)
    R[0, 1] = 2 * (x * y - z * w)
    R[0, 2] = 2 * (x * z + y * w)
    R[1, 0] = 2 * (x * y + z * w)
    R[1, 1] = 1 - 2 * (x * x + z * z)
    R[1, 2] = 2 * (y * z - x * w)
    R[2, 0] = 2 * (x * z - y * w)
    R[2, 1] = 2 * (y * z + x * w)
    R[2, 2] = 1 - 2 * (x * x + y * y)


@njit(cache=True, forceinline=True, error_model="numpy")
def rotmat_into(q: FloatArray, R: FloatArray) -> None:
    """``R = R(q)`` of a unit quaternion (x, y, z, w), R of shape (3, 3)."""
    _rotmat_of(q[0], q[1], q[2], q[3], R)


@njit(cache=True, forceinline=True, error_model="numpy")
def slerp_rotmat_of(
    ax: float,
    ay: float,
    az: float,
    aw: float,
    bx: float,
    by: float,
    bz: float,
    bw: float,
    s: float,
    R: FloatArray,
) -> None:
    """``R`` of the rotation a fraction ``s`` from unit quaternion ``a`` to ``b`` (x, y, z, w).

    ``q = a ⊗ Exp(s Log(a⁻¹ ⊗ b))``, as :func:`estwork.conventions.quat_slerp_floats` computes
    it (the shorter way round).
    """
    # d = a⁻¹ ⊗ b
    dx = aw * bx - ax * bw - ay * bz + az * by
    dy = aw * by + ax * bz - ay * bw - az * bx
    dz = aw * bz - ax * by + ay * bx - az * bw
    dw = aw * bw + ax * bx + ay * by + az * bz
    if dw < 0:
        dx, dy, dz, dw = -dx, -dy, -dz, -dw
    n = math.sqrt(dx * dx + dy * dy + dz * dz)
    k = 2.0 / max(dw, 1e-300) * (1 - n * n / (3 * dw * dw)) if n < 1e-8 else 2.0 * math.atan2(n, dw) / n
    t0, t1, t2 = s * (dx * k), s * (dy * k), s * (dz * k)  # s Log(d)
    angle = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
    if angle < 1e-8:
        half = 0.5 - angle * angle / 48.0
        ex, ey, ez, ew = t0 * half, t1 * half, t2 * half, 1.0 - angle * angle / 8.0
    else:
        sn = math.sin(angle / 2) / angle
        c = math.cos(angle / 2)
        if c < 0.0:
            sn, c = -sn, -c
        ex, ey, ez, ew = t0 * sn, t1 * sn, t2 * sn, c
    _rotmat_of(  # a ⊗ Exp(s Log(d))
        aw * ex + ax * ew + ay * ez - az * ey,
        aw * ey - ax * ez + ay * ew + az * ex,
        aw * ez + ax * ey - ay * ex + az * ew,
        aw * ew - ax * ex - ay * ey - az * ez,
        R,
    )


@njit(cache=True, forceinline=True, error_model="numpy")
def cut_start(t_ns: IntArray, i: int) -> int:
    """The sample whose attitude a filter holds when it cuts sample ``i``'s step: ``i − 1``, or the
    first of the samples stamped as ``i − 1`` (the later ones were skipped: no time passed)."""
    j = i - 1
    while j > 0 and t_ns[j - 1] == t_ns[j]:
        j -= 1
    return j


@njit(cache=True, forceinline=True, error_model="numpy")
def slerp_rotmat_into(Q: FloatColumns, i0: int, i1: int, s: float, R: FloatArray) -> None:
    """:func:`slerp_rotmat_of` from sample ``i0`` to ``i1`` of quaternion columns ``Q = (x, y, z, w)``."""
    slerp_rotmat_of(Q[0][i0], Q[1][i0], Q[2][i0], Q[3][i0], Q[0][i1], Q[1][i1], Q[2][i1], Q[3][i1], s, R)
    hold(Q, R)


@njit(cache=True, forceinline=True, error_model="numpy")
def rotmat_at_into(Q: FloatColumns, i: int, R: FloatArray) -> None:
    """``R = R(q_i)`` of sample ``i`` of unit quaternions given as columns ``Q = (x, y, z, w)``, each (N,)."""
    _rotmat_of(Q[0][i], Q[1][i], Q[2][i], Q[3][i], R)
    hold(Q, R)


@njit(cache=True, forceinline=True, error_model="numpy")
def skew_into(v: FloatArray, K: FloatArray) -> None:
    """``K = [v]×`` with ``[v]× u = v × u``, shape (3, 3)."""
    K[0, 0] = 0.0
    K[0, 1] = -v[2]
    K[0, 2] = v[1]
    K[1, 0] = v[2]
    K[1, 1] = 0.0
    K[1, 2] = -v[0]
    K[2, 0] = -v[1]
    K[2, 1] = v[0]
    K[2, 2] = 0.0


@njit(cache=True, forceinline=True, error_model="numpy")
def qmul_into(a: FloatArray, b: FloatArray, out: FloatArray) -> None:
    """Hamilton product ``out = a ⊗ b`` (not canonicalised); ``out`` may not alias a or b."""
    ax, ay, az, aw = a[0], a[1], a[2], a[3]
    bx, by, bz, bw = b[0], b[1], b[2], b[3]
    out[0] = aw * bx + ax * bw + ay * bz - az * by
    out[1] = aw * by - ax * bz + ay * bw + az * bx
    out[2] = aw * bz + ax * by - ay * bx + az * bw
    out[3] = aw * bw - ax * bx - ay * by - az * bz


@njit(cache=True, forceinline=True, error_model="numpy")
def qexp_into(phi: FloatArray, out: FloatArray) -> None:
    """``out = Exp(φ)`` of a rotation vector [rad], as :func:`estwork.conventions.qexp`."""
    angle = math.sqrt(phi[0] ** 2 + phi[1] ** 2 + phi[2] ** 2)
    if angle < 1e-8:
        half = 0.5 - angle * angle / 48.0
        out[0] = phi[0] * half
        out[1] = phi[1] * half
        out[2] = phi[2] * half
        out[3] = 1.0 - angle * angle / 8.0
        return
    s = math.sin(angle / 2) / angle
    out[0] = phi[0] * s
    out[1] = phi[1] * s
    out[2] = phi[2] * s
    out[3] = math.cos(angle / 2)


@njit_borrowing
def qlog_into(q: FloatArray, out: FloatArray) -> None:
    """``out = Log(q)`` [rad] with angle ≤ π, as :func:`estwork.conventions.qlog`."""
    x, y, z, w = q[0], q[1], q[2], q[3]
    if w < 0:
        x, y, z, w = -x, -y, -z, -w
    n = math.sqrt(x * x + y * y + z * z)
    if n < 1e-8:
        c = (1 - n * n / (3 * w * w)) / max(w, 1e-300)
        out[0] = 2 * x * c
        out[1] = 2 * y * c
        out[2] = 2 * z * c
        return
    s = 2.0 * math.atan2(n, w) / n
    out[0] = x * s
    out[1] = y * s
    out[2] = z * s


@njit(cache=True, forceinline=True, error_model="numpy")
def qexp_jr_into(phi: FloatArray, q: FloatArray, J: FloatArray, K: FloatArray) -> None:
    """``q = Exp(φ)`` (as :func:`qexp_into`) and ``J = J_r(φ)`` (as
    :func:`estwork.conventions.right_jacobian`) from one sine and cosine of the half angle; K is
    scratch (3, 3)."""
    angle = math.sqrt(phi[0] ** 2 + phi[1] ** 2 + phi[2] ** 2)
    if angle < 1e-8:
        qexp_into(phi, q)
        _jr_into(phi, 0.5, 1.0 / 6.0, J, K)
        return
    sh, ch = math.sin(angle / 2), math.cos(angle / 2)
    s = sh / angle
    q[0], q[1], q[2], q[3] = phi[0] * s, phi[1] * s, phi[2] * s, ch
    if angle < 1e-6:
        _jr_into(phi, 0.5, 1.0 / 6.0, J, K)
    else:
        _jr_into(phi, 2 * sh * sh / (angle * angle), (angle - 2 * sh * ch) / (angle * angle * angle), J, K)


@njit(cache=True, forceinline=True, error_model="numpy")
def _jr_into(phi: FloatArray, a: float, b: float, J: FloatArray, K: FloatArray) -> None:
    """``J = I − a [φ]× + b [φ]×²``; K is scratch (3, 3)."""
    skew_into(phi, K)
    for i in range(3):
        for j in range(3):
            kk = K[i, 0] * K[0, j] + K[i, 1] * K[1, j] + K[i, 2] * K[2, j]
            J[i, j] = (1.0 if i == j else 0.0) - a * K[i, j] + b * kk


@njit_borrowing
def inverse_into(S: FloatArray, k: int, out: FloatArray, work: FloatArray) -> bool:
    """``out[:k, :k] = S[:k, :k]⁻¹`` by Gauss-Jordan with partial pivoting.

    Args:
        S: Matrix, at least (k, k); not modified.
        k: Size.
        out: Result, at least (k, k).
        work: Scratch, at least (k, k).

    Returns:
        False when a pivot is exactly zero (numpy's ``LinAlgError: Singular matrix``).
    """
    for i in range(k):
        for j in range(k):
            work[i, j] = S[i, j]
            out[i, j] = 1.0 if i == j else 0.0
    for c in range(k):
        p = c
        best = abs(work[c, c])
        for r in range(c + 1, k):
            if abs(work[r, c]) > best:
                best = abs(work[r, c])
                p = r
        if best == 0.0:
            return False
        if p != c:
            for j in range(k):
                work[c, j], work[p, j] = work[p, j], work[c, j]
                out[c, j], out[p, j] = out[p, j], out[c, j]
        d = 1.0 / work[c, c]
        for j in range(k):
            work[c, j] *= d
            out[c, j] *= d
        for r in range(k):
            if r != c:
                m = work[r, c]
                if m != 0.0:
                    for j in range(k):
                        work[r, j] -= m * work[c, j]
                        out[r, j] -= m * out[c, j]
    hold(S, out, work)
    return True


@njit_borrowing
def nis_cholesky(nu: FloatArray, S: FloatArray, k: int, L: FloatArray, w: FloatArray) -> float:
    """``νᵀ S⁻¹ ν`` through a Cholesky solve; inf when S is not positive definite.

    Mirrors :func:`estwork.filters.base.nis_of`.  ``L`` (k, k) and ``w`` (k,) are scratch.
    """
    for i in range(k):
        for j in range(i + 1):
            s = S[i, j]
            for m in range(j):
                s -= L[i, m] * L[j, m]
            if i == j:
                if not s > 0.0:
                    return math.inf
                L[i, i] = math.sqrt(s)
            else:
                L[i, j] = s / L[j, j]
    total = 0.0
    for i in range(k):
        s = nu[i]
        for m in range(i):
            s -= L[i, m] * w[m]
        w[i] = s / L[i, i]
        total += w[i] * w[i]
    hold(nu, S, L, w)
    return total


@njit_borrowing
def innovation_covariance_out(S: FloatArray, L: FloatArray, k: int, nis: float, out: FloatArray) -> None:
    """``out[6:6+k] = diag S`` and ``out[12] = log det S`` from ``L``, the factor of :func:`nis_cholesky`.

    ``nis`` inf (S not positive definite) leaves no factor: the log determinant is then NaN.
    """
    for i in range(k):
        out[6 + i] = S[i, i]
    if math.isfinite(nis):
        total = 0.0
        for i in range(k):
            total += math.log(L[i, i])
        out[12] = 2.0 * total
    else:
        out[12] = math.nan
    hold(S, L, out)


@njit(cache=True, forceinline=True, error_model="numpy")
def lu_quadratic(A: FloatArray, e: FloatArray, k: int, work: FloatArray, y: FloatArray) -> float:
    """``eᵀ A⁻¹ e`` by an LU solve with partial pivoting (``np.linalg.solve``); inf if singular.

    Args:
        A: Matrix, at least (k, k); not modified.
        e: Vector, at least (k,).
        k: Size.
        work: Scratch, at least (k, k).
        y: Scratch, at least (k,).
    """
    for i in range(k):
        y[i] = e[i]
        for j in range(k):
            work[i, j] = A[i, j]
    for c in range(k):
        p = c
        best = abs(work[c, c])
        for r in range(c + 1, k):
            if abs(work[r, c]) > best:
                best = abs(work[r, c])
                p = r
        if best == 0.0:
            return math.inf
        if p != c:
            for j in range(k):
                work[c, j], work[p, j] = work[p, j], work[c, j]
            y[c], y[p] = y[p], y[c]
        for r in range(c + 1, k):
            m = work[r, c] / work[c, c]
            for j in range(c, k):
                work[r, j] -= m * work[c, j]
            y[r] -= m * y[c]
    total = 0.0
    for i in range(k - 1, -1, -1):
        s = y[i]
        for j in range(i + 1, k):
            s -= work[i, j] * y[j]
        y[i] = s / work[i, i]
    for i in range(k):
        total += e[i] * y[i]
    hold(A, e, work, y)
    return total
