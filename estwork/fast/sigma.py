"""The unscented transform of filterpy's ``UnscentedKalmanFilter``, compiled, step for step.

Merwe scaled sigma points ``χ_0 = x``, ``χ_k = x + U_k``, ``χ_{n+k} = x − U_k`` with
``Uᵀ U = (λ + n) P`` (the rows of the Cholesky factor's transpose, ``psd_sqrt``'s
eigen-decomposition when P is not positive definite), the weighted mean and
covariance of the transformed points, and the update
``K = P_xz S⁻¹``, ``x = x + K ν``, ``P = P − K S Kᵀ``.

The weights are of order ±1e6 (α = 1e-3), so every sum is formed as filterpy forms
it: the means and covariances through ``np.dot`` (BLAS in both), the cross
covariance point by point, the factor and the inverse through
:mod:`estwork.fast.lapack`.  Each function works in the arrays of a workspace
(:func:`unpack` of :func:`sigma_workspace`), indexed in place.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from estwork.fast.lapack import cholesky_upper_into, inverse_gesv_into, pivots
from estwork.fast.layout import STATUS_COV_NOT_FINITE, STATUS_OK, STATUS_SINGULAR
from estwork.fast.linalg import innovation_covariance_out, nis_cholesky, njit_owning
from estwork.typing import FloatArray, IntArray

__all__ = [
    "PackedWorkspace",
    "SigmaWorkspace",
    "merwe_scale",
    "sigma_points",
    "sigma_update",
    "sigma_workspace",
    "unpack",
    "unscented_moments",
]

SigmaWorkspace = tuple[NDArray[Any], ...]
"""The views of :func:`unpack` (float64, C order; ``IPIV`` LAPACK integers)."""
PackedWorkspace = tuple[FloatArray, IntArray]
"""What :func:`sigma_workspace` makes: one float buffer and the pivots."""

# workspace items: n state size, d measurement size, m = 2n + 1 points
WM, WC = 0, 1  # weights of the mean and of the covariance, (m,)
SIG, SF, Y, B = 2, 3, 4, 5  # sigma points, transformed points, residuals, Wc-weighted residuals (m, n)
U, FAC = 6, 7  # square root of (λ + n) P, factor scratch (n, n)
SH, YH, BH = 8, 9, 10  # measurement points, residuals, weighted residuals (m, d)
S, SW, SI = 11, 12, 13  # innovation covariance, scratch, inverse (d, d)
PXZ, K = 14, 15  # cross covariance, gain (n, d)
KS = 16  # S Kᵀ (d, n)
KSK = 17  # K S Kᵀ (n, n)
XM, KY = 18, 19  # mean, gain times innovation (n,)
ZP, NU = 20, 21  # predicted measurement, innovation (d,)
V3 = 22  # 3-vectors (8, 3)
Q4 = 23  # quaternions (8, 4)
EIG = 24  # square-root fallback: symmetric part (n, n)
IPIV = 25  # pivots (d,)
R33 = 26  # rotation matrices (4, 3, 3)


def merwe_scale(n: int, alpha: float, kappa: float) -> float:
    """``λ + n`` of filterpy's ``MerweScaledSigmaPoints`` (the factor of P in its square root)."""
    lambda_ = alpha**2 * (n + kappa) - n
    return lambda_ + n


def _shapes(n: int, d: int) -> tuple[tuple[int, ...], ...]:
    """Shapes of the float items of the workspace, in index order (``IPIV`` left out)."""
    m = 2 * n + 1
    return (
        (m,),
        (m,),
        *([(m, n)] * 4),
        (n, n),
        (n, n),
        *([(m, d)] * 3),
        *([(d, d)] * 3),
        (n, d),
        (n, d),
        (d, n),
        (n, n),
        (n,),
        (n,),
        (d,),
        (d,),
        (8, 3),
        (8, 4),
        (n, n),
    )


def sigma_workspace(n: int, d: int, alpha: float, beta: float, kappa: float) -> PackedWorkspace:
    """Packed arrays for a filter of ``n`` states and ``d`` measured values, with filterpy's Merwe weights.

    The weights are computed as ``MerweScaledSigmaPoints._compute_weights`` computes them.  One
    float buffer (``[n, d, items…]``) and the pivots travel through the event loop; the models
    :func:`unpack` them into the views they index.
    """
    m = 2 * n + 1
    lambda_ = alpha**2 * (n + kappa) - n
    c = 0.5 / (n + lambda_)
    Wc = np.full(m, c)
    Wm = np.full(m, c)
    Wc[0] = lambda_ / (n + lambda_) + (1 - alpha**2 + beta)
    Wm[0] = lambda_ / (n + lambda_)
    size = sum(int(np.prod(shape)) for shape in _shapes(n, d)) + 4 * 9
    buf = np.zeros(2 + size)
    buf[0], buf[1] = n, d
    buf[2 : 2 + m] = Wm
    buf[2 + m : 2 + 2 * m] = Wc
    return buf, pivots(d)


@njit_owning
def unpack(packed: PackedWorkspace) -> SigmaWorkspace:
    """The views of a packed workspace, indexed by ``WM`` … ``R33`` (no copy)."""
    buf = packed[0]
    n, d = int(buf[0]), int(buf[1])
    m = 2 * n + 1
    o = 2
    wm = buf[o : o + m]
    o += m
    wc = buf[o : o + m]
    o += m
    mn = buf[o : o + 4 * m * n].reshape((4, m, n))
    o += 4 * m * n
    nn = buf[o : o + 2 * n * n].reshape((2, n, n))
    o += 2 * n * n
    md = buf[o : o + 3 * m * d].reshape((3, m, d))
    o += 3 * m * d
    dd = buf[o : o + 3 * d * d].reshape((3, d, d))
    o += 3 * d * d
    nd = buf[o : o + 2 * n * d].reshape((2, n, d))
    o += 2 * n * d
    dn = buf[o : o + d * n].reshape((d, n))
    o += d * n
    ksk = buf[o : o + n * n].reshape((n, n))
    o += n * n
    vn = buf[o : o + 2 * n].reshape((2, n))
    o += 2 * n
    vd = buf[o : o + 2 * d].reshape((2, d))
    o += 2 * d
    v3 = buf[o : o + 24].reshape((8, 3))
    o += 24
    q4 = buf[o : o + 32].reshape((8, 4))
    o += 32
    eig = buf[o : o + n * n].reshape((n, n))
    o += n * n
    r33 = buf[o : o + 36].reshape((4, 3, 3))
    return (
        wm,
        wc,
        mn[0],
        mn[1],
        mn[2],
        mn[3],
        nn[0],
        nn[1],
        md[0],
        md[1],
        md[2],
        dd[0],
        dd[1],
        dd[2],
        nd[0],
        nd[1],
        dn,
        ksk,
        vn[0],
        vn[1],
        vd[0],
        vd[1],
        v3,
        q4,
        eig,
        packed[1],
        r33,
    )


@njit_owning
def _sqrt_fallback(P: FloatArray, scale: float, ws: SigmaWorkspace) -> bool:
    """``psd_sqrt``'s symmetric root of ``scale·P`` when Cholesky fails; False if P is not finite."""
    n = P.shape[0]
    M = ws[EIG]
    for i in range(n):
        for j in range(n):
            if not math.isfinite(P[i, j]):
                return False
    for i in range(n):
        for j in range(n):
            M[i, j] = (scale * P[i, j] + scale * P[j, i]) / 2
    w, V = np.linalg.eigh(M)
    for k in range(n):
        r = math.sqrt(max(w[k], 0.0))
        for i in range(n):
            ws[U][k, i] = V[i, k] * r
    return True


@njit_owning
def sigma_points(x: FloatArray, P: FloatArray, scale: float, ws: SigmaWorkspace) -> int:
    """``ws[SIG]`` = the sigma points of mean ``x`` (n,) and covariance ``P`` (n, n).

    Returns:
        ``STATUS_OK``, or ``STATUS_COV_NOT_FINITE`` when P has a non-finite entry (no root).
    """
    n = x.shape[0]
    if not cholesky_upper_into(P, scale, ws[U], ws[FAC]) and not _sqrt_fallback(P, scale, ws):
        return STATUS_COV_NOT_FINITE
    for i in range(n):
        ws[SIG][0, i] = x[i]
    for k in range(n):
        for i in range(n):
            ws[SIG][k + 1, i] = x[i] + ws[U][k, i]
            ws[SIG][n + k + 1, i] = x[i] - ws[U][k, i]
    return STATUS_OK


@njit_owning
def unscented_moments(ws: SigmaWorkspace, P: FloatArray) -> None:
    """``ws[XM]``, ``P`` = weighted mean and covariance of the transformed points ``ws[SF]`` (no noise)."""
    m, n = ws[SF].shape
    np.dot(ws[WM], ws[SF], ws[XM])
    for s in range(m):
        for i in range(n):
            ws[Y][s, i] = ws[SF][s, i] - ws[XM][i]
            ws[B][s, i] = ws[WC][s] * ws[Y][s, i]
    np.dot(ws[Y].T, ws[B], P)


@njit_owning
def sigma_update(
    xu: FloatArray,
    P: FloatArray,
    r_diag: FloatArray,
    use_gate: bool,
    threshold: float,
    ws: SigmaWorkspace,
    w: FloatArray,
    nu: FloatArray,
) -> tuple[float, bool, int]:
    """filterpy's ``update`` from the measurement points ``ws[SH]`` and the measurement ``ws[NU]``.

    Args:
        xu: The filter's mean (the sigma points' centre), shape (n,).
        P: Covariance (n, n), updated in place when accepted.
        r_diag: Measurement variances, shape (≥ d,).
        use_gate: Whether ``threshold`` bounds the NIS.
        threshold: NIS bound.
        ws: Workspace: ``SIG`` the sigma points of ``xu``, ``P``; ``SH`` their measurement
            predictions; ``NU`` holds z on entry and ν = z − ẑ on return; ``KY`` gets K ν.
        w: Scratch, shape (≥ d,).
        nu: Out: ν in ``nu[:d]``, diag S in ``nu[6:6+d]``, log det S in ``nu[12]``, shape (13,).

    Returns:
        ``(nis, accepted, status)``; ``status`` ``STATUS_SINGULAR`` when S has no inverse.
    """
    m, d = ws[SH].shape
    n = xu.shape[0]
    np.dot(ws[WM], ws[SH], ws[ZP])
    for s in range(m):
        for a in range(d):
            ws[YH][s, a] = ws[SH][s, a] - ws[ZP][a]
            ws[BH][s, a] = ws[WC][s] * ws[YH][s, a]
    np.dot(ws[YH].T, ws[BH], ws[S])
    for a in range(d):
        ws[S][a, a] += r_diag[a]
        ws[NU][a] = ws[NU][a] - ws[ZP][a]
        nu[a] = ws[NU][a]
    nis = nis_cholesky(nu, ws[S], d, ws[SW], w)
    innovation_covariance_out(ws[S], ws[SW], d, nis, nu)
    if use_gate and nis > threshold:
        return nis, False, STATUS_OK
    if not inverse_gesv_into(ws[S], ws[SI], ws[SW], ws[IPIV]):
        return nis, False, STATUS_SINGULAR
    for i in range(n):
        for a in range(d):
            ws[PXZ][i, a] = 0.0
    for s in range(m):  # P_xz += Wc_s (χ_s − x)(ẑ_s − ẑ)ᵀ, point by point
        for i in range(n):
            dx = ws[SIG][s, i] - xu[i]
            for a in range(d):
                ws[PXZ][i, a] += ws[WC][s] * (dx * (ws[SH][s, a] - ws[ZP][a]))
    np.dot(ws[PXZ], ws[SI], ws[K])
    np.dot(ws[K], ws[NU], ws[KY])
    np.dot(ws[S], ws[K].T, ws[KS])
    np.dot(ws[K], ws[KS], ws[KSK])
    for i in range(n):
        for j in range(n):
            P[i, j] = P[i, j] - ws[KSK][i, j]
    return nis, True, STATUS_OK
