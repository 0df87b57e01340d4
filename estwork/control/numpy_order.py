"""Compiled helpers that round as the numpy formulation of estwork's small-vector code does.

The controllers and the closed loop's sensor synthesis were written with numpy on 3- and
4-vectors; their compiled kernels must give the same floats.  Elementwise arithmetic and the C
library's ``sin``, ``cos``, ``atan2``, ``asin``, ``exp`` and ``sqrt`` agree as they are; what
differs is made explicit here:

- a 3×3 by 3×3 product (OpenBLAS ``dgemm``) sums each entry with fused multiply-adds in ``k``
  order, ``c_ij = fma(a_i2, b_2j, fma(a_i1, b_1j, a_i0 b_0j))`` (:func:`matmul3_into`);
- a C-ordered 3×3 matrix times a vector (``dgemv``, transposed kernel) is
  ``y_i = fma(a_i2, x_2, fma(a_i0, x_0, a_i1 x_1))`` (:func:`matvec3`); its transpose times a
  vector sums plainly, ``(a_0i x_0 + a_1i x_1) + a_2i x_2`` (:func:`matvec3_t`), as does a
  C-ordered n×4 matrix in pairs, ``(a_i0 x_0 + a_i2 x_2) + (a_i1 x_1 + a_i3 x_3)`` (:func:`matvec4`);
- a dot product of up to four entries (``ddot``, and ``np.linalg.norm``) sums in order (:func:`dot`);
- ``np.float64 ** 2`` is the C library's ``pow``, which is not always ``x·x`` (:func:`libm_pow`);
- ``np.clip`` keeps NaN, and ``-0.0`` at a zero lower bound (:func:`clip`).

Quaternions are x, y, z, w; the ``q*_into`` helpers mirror the ``*_single`` functions of
:mod:`estwork.conventions`, canonicalisation included.

The orders are those of numpy's bundled OpenBLAS on x86-64 with AVX2 and FMA (its Haswell
kernels, which Zen uses too) and of glibc's ``pow``.  A BLAS that rounds otherwise (other
kernels, AVX-512) makes numpy differ from these helpers in the last bits; the compiled code
stays the same everywhere, and the tests hold it to numpy within 1e-12 per step and 1e-9 over
a whole flight.
"""

from __future__ import annotations

import math
from typing import Any

from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from estwork.typing import FloatArray

__all__ = [
    "clip",
    "dot",
    "fma",
    "libm_pow",
    "matmul3_into",
    "matvec3",
    "matvec3_t",
    "matvec4",
    "qconj_into",
    "qexp_into",
    "qlog_into",
    "qmul_into",
    "rotmat_into",
]


def _fma_typing(typingctx: object, a: types.Type, b: types.Type, c: types.Type) -> tuple[object, object]:
    """``a b + c`` rounded once (LLVM's ``llvm.fma.f64``)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context: object, builder: ir.IRBuilder, signature: object, args: list[ir.Value]) -> ir.Value:
        d = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.fma", [d], ir.FunctionType(d, [d, d, d]))
        return builder.call(fn, args)

    return sig, codegen


_fma: Any = intrinsic(_fma_typing)


@njit(cache=True, inline="always")
def fma(a: float, b: float, c: float) -> float:  # pragma: no cover - compiled
    """``a b + c`` with one rounding."""
    return float(_fma(a, b, c))


@njit(cache=True, inline="always")
def clip(x: float, lo: float, hi: float) -> float:  # pragma: no cover - compiled
    """``np.clip(x, lo, hi)`` of one float: NaN passes, ``-0.0`` stays ``-0.0`` at a zero bound."""
    if x < lo:  # noqa: PLR1730  # comparisons spelled out: NaN and -0.0 as np.clip treats them
        x = lo
    if x > hi:  # noqa: PLR1730
        x = hi
    return x


@njit(cache=True, inline="always")
def rotmat_into(q: FloatArray, R: FloatArray) -> None:  # noqa: N803  # pragma: no cover - compiled
    """``R = R(q)`` of a unit quaternion (x, y, z, w), as ``quat_to_rotmat_single``; R (3, 3)."""
    x, y, z, w = q[0], q[1], q[2], q[3]
    R[0, 0] = 1 - 2 * (y * y + z * z)
    R[0, 1] = 2 * (x * y - z * w)
    R[0, 2] = 2 * (x * z + y * w)
    R[1, 0] = 2 * (x * y + z * w)
    R[1, 1] = 1 - 2 * (x * x + z * z)
    R[1, 2] = 2 * (y * z - x * w)
    R[2, 0] = 2 * (x * z - y * w)
    R[2, 1] = 2 * (y * z + x * w)
    R[2, 2] = 1 - 2 * (x * x + y * y)


@njit(cache=True, inline="always")
def matmul3_into(A: FloatArray, B: FloatArray, C: FloatArray, trans_a: bool) -> None:  # noqa: N803  # pragma: no cover - compiled
    """``C = A B`` (or ``Aᵀ B`` with ``trans_a``) rounded as OpenBLAS ``dgemm``; all (3, 3)."""
    for i in range(3):
        for j in range(3):
            if trans_a:
                a0, a1, a2 = A[0, i], A[1, i], A[2, i]
            else:
                a0, a1, a2 = A[i, 0], A[i, 1], A[i, 2]
            C[i, j] = fma(a2, B[2, j], fma(a1, B[1, j], a0 * B[0, j]))


@njit(cache=True, inline="always")
def matvec3(A: FloatArray, x0: float, x1: float, x2: float, i: int) -> float:  # noqa: N803  # pragma: no cover - compiled
    """Row ``i`` of ``A x`` for a C-ordered (3, 3) ``A``, rounded as OpenBLAS ``dgemv``."""
    return float(fma(A[i, 2], x2, fma(A[i, 0], x0, A[i, 1] * x1)))


@njit(cache=True, inline="always")
def matvec4(A: FloatArray, x: FloatArray, i: int) -> float:  # noqa: N803  # pragma: no cover - compiled
    """Row ``i`` of ``A x`` for a C-ordered (n, 4) ``A``, rounded as OpenBLAS ``dgemv``."""
    return float((A[i, 0] * x[0] + A[i, 2] * x[2]) + (A[i, 1] * x[1] + A[i, 3] * x[3]))


def _pow_typing(typingctx: object, x: types.Type, y: types.Type) -> tuple[object, object]:
    """The C library's ``pow``, declared ``nobuiltin`` so that LLVM keeps the call."""
    sig = types.float64(types.float64, types.float64)

    def codegen(context: object, builder: ir.IRBuilder, signature: object, args: list[ir.Value]) -> ir.Value:
        d = ir.DoubleType()
        fn = builder.module.globals.get("pow")
        if fn is None:
            fn = ir.Function(builder.module, ir.FunctionType(d, [d, d]), name="pow")
            fn.attributes.add("nobuiltin")
        return builder.call(fn, args)

    return sig, codegen


_pow: Any = intrinsic(_pow_typing)


@njit(cache=True, inline="always")
def libm_pow(x: float, y: float) -> float:  # pragma: no cover - compiled
    """``x ** y`` as numpy computes it on float64 scalars (C ``pow``)."""
    return float(_pow(x, y))


@njit(cache=True, inline="always")
def matvec3_t(A: FloatArray, x0: float, x1: float, x2: float, i: int) -> float:  # noqa: N803  # pragma: no cover - compiled
    """Row ``i`` of ``Aᵀ x`` for a C-ordered (3, 3) ``A``, rounded as OpenBLAS ``dgemv``."""
    return float((A[0, i] * x0 + A[1, i] * x1) + A[2, i] * x2)


@njit(cache=True, inline="always")
def dot(a: FloatArray, b: FloatArray) -> float:  # pragma: no cover - compiled
    """``a · b`` of up to four entries, summed in order as OpenBLAS ``ddot``."""
    acc = a[0] * b[0]
    for i in range(1, a.shape[0]):
        acc = acc + a[i] * b[i]
    return float(acc)


@njit(cache=True, inline="always")
def qmul_into(a: FloatArray, b: FloatArray, out: FloatArray) -> None:  # pragma: no cover - compiled
    """``out = a ⊗ b`` with ``qw >= 0`` (``quat_multiply_single``); ``out`` may alias neither."""
    ax, ay, az, aw = a[0], a[1], a[2], a[3]
    bx, by, bz, bw = b[0], b[1], b[2], b[3]
    x = aw * bx + ax * bw + ay * bz - az * by
    y = aw * by - ax * bz + ay * bw + az * bx
    z = aw * bz + ax * by - ay * bx + az * bw
    w = aw * bw - ax * bx - ay * by - az * bz
    if w < 0.0:
        x, y, z, w = -x, -y, -z, -w
    out[0], out[1], out[2], out[3] = x, y, z, w


@njit(cache=True, inline="always")
def qconj_into(q: FloatArray, out: FloatArray) -> None:  # pragma: no cover - compiled
    """``out = q⁻¹`` with ``qw >= 0`` (``quat_conjugate_single``)."""
    if q[3] < 0.0:
        out[0], out[1], out[2], out[3] = q[0], q[1], q[2], -q[3]
    else:
        out[0], out[1], out[2], out[3] = -q[0], -q[1], -q[2], q[3]


@njit(cache=True, inline="always")
def qexp_into(phi: FloatArray, out: FloatArray) -> None:  # pragma: no cover - compiled
    """``out = Exp(φ)`` with ``qw >= 0`` (``quat_exp_single`` of a float64 array)."""
    angle = math.sqrt(libm_pow(phi[0], 2.0) + libm_pow(phi[1], 2.0) + libm_pow(phi[2], 2.0))
    if angle < 1e-8:
        half = 0.5 - angle * angle / 48.0  # sin(θ/2)/θ to second order
        out[0], out[1], out[2] = phi[0] * half, phi[1] * half, phi[2] * half
        out[3] = 1.0 - angle * angle / 8.0
        return
    s = math.sin(angle / 2) / angle
    c = math.cos(angle / 2)
    if c < 0.0:
        s, c = -s, -c
    out[0], out[1], out[2], out[3] = phi[0] * s, phi[1] * s, phi[2] * s, c


@njit(cache=True, inline="always")
def qlog_into(q: FloatArray, out: FloatArray) -> None:  # pragma: no cover - compiled
    """``out = Log(q)``, angle in [0, π] (``quat_log_single``), shape (3,)."""
    x, y, z, w = q[0], q[1], q[2], q[3]
    if w < 0:
        x, y, z, w = -x, -y, -z, -w
    n = math.sqrt(x * x + y * y + z * z)
    if n < 1e-8:
        den = 1e-300 if w < 1e-300 else w
        k = 1 - n * n / (3 * w * w)
        out[0], out[1], out[2] = 2 * x / den * k, 2 * y / den * k, 2 * z / den * k
        return
    angle = 2.0 * math.atan2(n, w)
    out[0], out[1], out[2] = x * (angle / n), y * (angle / n), z * (angle / n)
