"""Filter consistency: NEES and NIS against their chi-square bands, innovation whiteness.

A consistent filter's normalised estimation error squared ``εᵢ = eᵢᵀ Pᵢ⁻¹ eᵢ`` of a
k-dimensional block is χ²(k); so is the NIS ``νᵢᵀ Sᵢ⁻¹ νᵢ`` of a k-dimensional
measurement.  Two bands are reported (Bar-Shalom, Li and Kirubarajan 2001, §5.4):

- per sample: ``[χ²_k(0.025), χ²_k(0.975)]``, with the fraction of samples inside it;
- for the mean of N samples: ``[χ²_{Nk}(0.025), χ²_{Nk}(0.975)] / N``.

Whiteness: the normalised autocorrelation ``ρ(l)`` of an innovation sequence at lags
``1..L``, with the 95 % band ``±1.96/√N`` of a white sequence.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pandas as pd
from scipy.stats import chi2

from estwork.errors import DataError
from estwork.eval.trajectory import attitude_error_rotvec
from estwork.io.truth import associate_pv
from estwork.replay.estimates import Estimates
from estwork.typing import FloatArray, IntArray

__all__ = [
    "NEES_COLUMN",
    "NeesResult",
    "NisResult",
    "WhitenessResult",
    "autocorrelation",
    "block_nees_values",
    "chi2_band",
    "chi2_mean_band",
    "innovation_whiteness",
    "nees",
    "nees_pv",
    "nees_values",
    "nis",
    "nis_values",
    "normalized_innovations",
    "state_nees",
    "with_nees",
]


def chi2_band(dof: int, probability: float = 0.95) -> tuple[float, float]:
    """Two-sided chi-square band holding ``probability`` of one ``dof``-dimensional sample."""
    tail = (1.0 - probability) / 2.0
    return float(chi2.ppf(tail, dof)), float(chi2.ppf(1.0 - tail, dof))


def chi2_mean_band(dof: int, count: float, probability: float = 0.95) -> tuple[float, float]:
    """Two-sided band of the mean of ``count`` independent χ²(dof) samples: ``χ²_{N·dof}⁻¹(…) / N``
    (``count`` may be an effective number of samples, :func:`integrated_time`)."""
    tail = (1.0 - probability) / 2.0
    return float(chi2.ppf(tail, count * dof) / count), float(chi2.ppf(1.0 - tail, count * dof) / count)


def integrated_time(values: FloatArray, window: float = 5.0) -> float:
    """Integrated autocorrelation time ``τ = 1 + 2 Σ_k ρ_k`` of a series, in samples (≥ 1).

    The sum stops at the first lag ``M ≥ window · τ(M)`` (Sokal's automatic window, as in
    emcee's ``integrated_time``); ``N / τ`` samples of the series carry as much information
    about its mean as that many independent ones.  One run's NEES values are such a series:
    the estimation error changes slowly from one IMU step to the next.

    Args:
        values: The series in time order, shape (N,) (finite).
        window: Sokal's window constant.

    Returns:
        ``τ``; 1 for a series shorter than 2 or a constant one.
    """
    x = np.asarray(values, dtype=np.float64)
    n = len(x)
    if n < 2 or not np.ptp(x) > 0.0:
        return 1.0
    d = x - x.mean()
    spectrum = np.fft.rfft(d, n=2 * n)
    acf = np.fft.irfft(spectrum * np.conj(spectrum))[:n]
    acf /= acf[0]
    taus = 2.0 * np.cumsum(acf) - 1.0
    inside = np.arange(n) < window * taus
    m = int(np.argmin(inside)) if not inside.all() else n - 1
    return max(1.0, float(taus[m]))


def _covariances(cov: FloatArray, n: int, k: int) -> FloatArray:
    c = np.asarray(cov, dtype=np.float64)
    if c.shape == (n, k):
        return np.asarray(np.einsum("ni,ij->nij", c, np.eye(k)), dtype=np.float64)
    if c.shape == (n, k, k):
        return c
    msg = f"Covariances must be (N, k, k) blocks or (N, k) variances with N={n}, k={k}; got {c.shape}"
    raise ValueError(msg)


def nees_values(error: FloatArray, cov: FloatArray) -> FloatArray:
    """``εᵢ = eᵢᵀ Pᵢ⁻¹ eᵢ`` per sample (by Cholesky; NaN where ``Pᵢ`` is not positive definite).

    Args:
        error: ``estimate − truth`` of one block, shape (N, k).
        cov: Covariance blocks, shape (N, k, k), or variances (diagonal), shape (N, k).

    Returns:
        NEES per sample, shape (N,).
    """
    e = np.asarray(error, dtype=np.float64)
    if e.ndim != 2:
        msg = f"NEES needs an (N, k) error; got {e.shape}"
        raise ValueError(msg)
    n, k = e.shape
    out = np.full(n, np.nan)
    var = np.asarray(cov, dtype=np.float64)
    if var.shape == (n, k):  # diagonal: positive definite where every variance is positive
        ok = np.isfinite(e).all(axis=1) & np.isfinite(var).all(axis=1) & (var > 0.0).all(axis=1)
        out[ok] = np.sum(e[ok] ** 2 / var[ok], axis=1)
        return out
    P = _covariances(cov, n, k)
    ok = np.isfinite(e).all(axis=1) & np.isfinite(P).all(axis=(1, 2))
    if not ok.any():
        return out
    try:
        L = np.linalg.cholesky(P[ok])
    except np.linalg.LinAlgError:
        vals = np.full(int(ok.sum()), np.nan)
        for m, (P_i, e_i) in enumerate(zip(P[ok], e[ok], strict=True)):
            try:
                L_i = np.linalg.cholesky(P_i)
            except np.linalg.LinAlgError:
                continue
            vals[m] = float(np.sum(np.linalg.solve(L_i, e_i) ** 2))
        out[ok] = vals
        return out
    # ε = ‖L⁻¹ e‖² with P = L Lᵀ
    w = np.linalg.solve(L, e[ok][:, :, None])[:, :, 0]
    out[ok] = np.sum(w**2, axis=1)
    return out


def normalized_innovations(nu: FloatArray, cov: FloatArray) -> FloatArray:
    """Whitened innovations ``L⁻¹ ν`` with ``S = L Lᵀ``: N(0, I) for a consistent filter.

    Args:
        nu: Innovations, shape (N, k).
        cov: Innovation covariances S, shape (N, k, k), or variances, shape (N, k).

    Returns:
        Normalised innovations, shape (N, k) (NaN rows where S is not positive definite).
    """
    e = np.asarray(nu, dtype=np.float64)
    if e.ndim != 2:
        msg = f"normalized_innovations needs an (N, k) innovation; got {e.shape}"
        raise ValueError(msg)
    n, k = e.shape
    S = _covariances(cov, n, k)
    out = np.full((n, k), np.nan)
    for i in range(n):
        try:
            L = np.linalg.cholesky(S[i])
        except np.linalg.LinAlgError:
            continue
        out[i] = np.linalg.solve(L, e[i])
    return out


def _fraction(values: FloatArray, lo: FloatArray | float, hi: FloatArray | float) -> float:
    return float(np.mean((values >= lo) & (values <= hi)))


@dataclass(frozen=True, slots=True)
class NeesResult:
    """NEES of one state block.

    Attributes:
        block: Block name (``p``, ``v``, ``th``, ``pv``, ``full`` ...), used in the keys.
        dof: Block dimension k.
        values: NEES per sample, shape (N,) (NaN where undefined).
        count: Finite samples N.
        mean: Mean NEES.
        mean_band: 95 % band of the mean of ``count_effective`` independent samples.
        sample_band: 95 % band of one sample.
        fraction_in_band: Fraction of finite samples inside ``sample_band``.
        count_effective: ``count / τ`` (:func:`integrated_time` of the values in time order).
    """

    block: str
    dof: int
    values: FloatArray
    count: int
    mean: float
    mean_band: tuple[float, float]
    sample_band: tuple[float, float]
    fraction_in_band: float
    count_effective: float = float("nan")

    @property
    def mean_in_band(self) -> bool:
        """Whether the mean NEES lies inside its band."""
        return self.mean_band[0] <= self.mean <= self.mean_band[1]

    def as_dict(self) -> dict[str, Any]:
        """``nees_<block>_mean``, ``_mean_band``, ``_band``, ``_in_band_fraction``, ``_dof``, ``_count``,
        ``_count_effective``."""
        tag = f"nees_{self.block}"
        return {
            f"{tag}_mean": self.mean,
            f"{tag}_mean_band": list(self.mean_band),
            f"{tag}_mean_in_band": self.mean_in_band,
            f"{tag}_band": list(self.sample_band),
            f"{tag}_in_band_fraction": self.fraction_in_band,
            f"{tag}_dof": self.dof,
            f"{tag}_count": self.count,
            f"{tag}_count_effective": self.count_effective,
        }


def nees(error: FloatArray, cov: FloatArray, *, block: str = "full", probability: float = 0.95) -> NeesResult:
    """NEES of a block with its chi-square bands.

    Args:
        error: ``estimate − truth``, shape (N, k) (attitude: the body rotation-vector error [rad]).
        cov: Covariance blocks, shape (N, k, k), or variances, shape (N, k).
        block: Name of the block, for :meth:`NeesResult.as_dict`.
        probability: Band probability.

    Returns:
        The NEES and its bands.

    Raises:
        DataError: No sample with a finite error and a positive-definite covariance.
    """
    values = nees_values(error, cov)
    finite = values[np.isfinite(values)]
    if not len(finite):
        msg = f"NEES of block {block!r}: no sample has a finite error and a positive-definite covariance"
        raise DataError(msg)
    k = int(np.asarray(error).shape[1])
    band = chi2_band(k, probability)
    n_eff = len(finite) / integrated_time(finite)  # one run's samples are correlated in time
    return NeesResult(
        block=block,
        dof=k,
        values=values,
        count=len(finite),
        mean=float(finite.mean()),
        mean_band=chi2_mean_band(k, n_eff, probability),
        sample_band=band,
        fraction_in_band=_fraction(finite, *band),
        count_effective=n_eff,
    )


def nis_values(nu: FloatArray, cov: FloatArray) -> FloatArray:
    """``νᵢᵀ Sᵢ⁻¹ νᵢ`` per sample; the same computation as :func:`nees_values`."""
    return nees_values(nu, cov)


@dataclass(frozen=True, slots=True)
class NisResult:
    """NIS of a measurement stream, possibly of mixed dimensions.

    Attributes:
        values: NIS per sample, shape (N,).
        dim: Measurement dimension per sample, shape (N,).
        count: Finite samples N.
        mean: Mean NIS.
        mean_band: 95 % band of the mean: ``χ²_{Σk}⁻¹(…) / N``.
        fraction_in_band: Fraction of finite samples inside their own ``χ²_k`` band.
    """

    values: FloatArray
    dim: IntArray
    count: int
    mean: float
    mean_band: tuple[float, float]
    fraction_in_band: float

    @property
    def mean_in_band(self) -> bool:
        """Whether the mean NIS lies inside its band."""
        return self.mean_band[0] <= self.mean <= self.mean_band[1]

    def sample_band(self, dim: int, probability: float = 0.95) -> tuple[float, float]:
        """Per-sample band of a ``dim``-dimensional measurement."""
        return chi2_band(dim, probability)

    def as_dict(self, prefix: str = "nis") -> dict[str, Any]:
        """``nis_mean``, ``nis_mean_band``, ``nis_mean_in_band``, ``nis_in_band_fraction``, ``nis_count``."""
        return {
            f"{prefix}_mean": self.mean,
            f"{prefix}_mean_band": list(self.mean_band),
            f"{prefix}_mean_in_band": self.mean_in_band,
            f"{prefix}_in_band_fraction": self.fraction_in_band,
            f"{prefix}_count": self.count,
        }


def nis(values: FloatArray, dim: IntArray | int, *, probability: float = 0.95) -> NisResult:
    """NIS with its chi-square bands (each sample against the band of its own dimension).

    Args:
        values: NIS per sample (the ``nis`` column of ``innovations.parquet``), shape (N,).
        dim: Measurement dimension per sample (the ``dim`` column), shape (N,), or one for all.
        probability: Band probability.

    Returns:
        The NIS and its bands.

    Raises:
        DataError: No finite sample.
    """
    v = np.asarray(values, dtype=np.float64).ravel()
    d = np.broadcast_to(np.asarray(dim, dtype=np.int64), v.shape).copy()
    ok = np.isfinite(v)
    if not ok.any():
        msg = "NIS: no finite sample; were any measurements applied?"
        raise DataError(msg)
    v_ok, d_ok = v[ok], d[ok]
    tail = (1.0 - probability) / 2.0
    lo = chi2.ppf(tail, d_ok)
    hi = chi2.ppf(1.0 - tail, d_ok)
    n = len(v_ok)
    total = int(d_ok.sum())
    mean_band = (float(chi2.ppf(tail, total) / n), float(chi2.ppf(1.0 - tail, total) / n))
    return NisResult(
        values=v,
        dim=d,
        count=n,
        mean=float(v_ok.mean()),
        mean_band=mean_band,
        fraction_in_band=_fraction(v_ok, lo, hi),
    )


def autocorrelation(x: FloatArray, max_lag: int) -> FloatArray:
    """Normalised autocorrelation ``ρ(l) = Σₜ x̃ₜ x̃ₜ₊ₗ / Σₜ x̃ₜ²`` (``x̃ = x − mean``), lags 1..L.

    Args:
        x: Sequence, shape (N,) or (N, k) (each column separately).
        max_lag: Largest lag L, 1 ≤ L < N.

    Returns:
        ``ρ(1..L)``, shape (L,) or (L, k).

    Raises:
        DataError: Too short or constant sequence, or non-finite values.
    """
    a = np.asarray(x, dtype=np.float64)
    flat = a.ndim == 1
    a2 = a[:, None] if flat else a
    n = len(a2)
    if max_lag < 1 or max_lag >= n:
        msg = f"Autocorrelation needs 1 <= max_lag < N; got max_lag={max_lag}, N={n}"
        raise DataError(msg)
    if not np.isfinite(a2).all():
        msg = "Autocorrelation got non-finite values; drop the gated or missing innovations first"
        raise DataError(msg)
    c = a2 - a2.mean(axis=0)
    denom = np.sum(c**2, axis=0)
    if np.any(denom <= 0.0):
        msg = "Autocorrelation of a constant sequence is undefined"
        raise DataError(msg)
    rho = np.array([np.sum(c[:-lag] * c[lag:], axis=0) for lag in range(1, max_lag + 1)]) / denom
    return np.asarray(rho[:, 0] if flat else rho, dtype=np.float64)


@dataclass(frozen=True, slots=True)
class WhitenessResult:
    """Whiteness of an innovation sequence.

    Attributes:
        lags: Lags 1..L, shape (L,).
        rho: Normalised autocorrelation per lag and component, shape (L, k).
        band: Half-width of the 95 % band of a white sequence, ``1.96/√N``.
        count: Sequence length N.
        fraction_in_band: Fraction of all ``rho`` values with ``|ρ| ≤ band``.
    """

    lags: IntArray
    rho: FloatArray
    band: float
    count: int
    fraction_in_band: float

    def as_dict(self, prefix: str = "innovation_acf") -> dict[str, Any]:
        """``innovation_acf_in_band_fraction``, ``_band``, ``_max_abs``, ``_max_lag``."""
        return {
            f"{prefix}_in_band_fraction": self.fraction_in_band,
            f"{prefix}_band": self.band,
            f"{prefix}_max_abs": float(np.max(np.abs(self.rho))),
            f"{prefix}_max_lag": int(self.lags[-1]),
        }


def innovation_whiteness(nu: FloatArray, max_lag: int = 20, *, z: float = 1.96) -> WhitenessResult:
    """Normalised autocorrelation of an innovation sequence and its white-noise band.

    Args:
        nu: Innovations in arrival order, shape (N,) or (N, k) (normalised ones compare
            components on one scale).
        max_lag: Largest lag L (clipped to N − 1).
        z: Band half-width in standard errors (1.96 for 95 %).

    Returns:
        The autocorrelations, their band ``z/√N`` and the fraction inside.

    Raises:
        DataError: Fewer than two samples, a constant component or non-finite values.
    """
    a = np.asarray(nu, dtype=np.float64)
    a2 = a[:, None] if a.ndim == 1 else a
    n = len(a2)
    if n < 2:
        msg = f"Innovation whiteness needs at least 2 samples; got {n}"
        raise DataError(msg)
    lag = min(max_lag, n - 1)
    rho = autocorrelation(a2, lag)
    band = z / np.sqrt(n)
    return WhitenessResult(
        lags=np.arange(1, lag + 1, dtype=np.int64),
        rho=rho,
        band=float(band),
        count=n,
        fraction_in_band=float(np.mean(np.abs(rho) <= band)),
    )


def _block_error(
    estimates: pd.DataFrame, prefix: str, truth: FloatArray
) -> tuple[FloatArray, FloatArray] | None:
    names = [f"{prefix}{a}" for a in "xyz"]
    if not {*names, *(f"var_{n}" for n in names)} <= set(estimates.columns):
        return None
    error = estimates[names].to_numpy(dtype=np.float64) - np.asarray(truth, dtype=np.float64)
    return error, estimates[[f"var_{n}" for n in names]].to_numpy(dtype=np.float64)


def state_nees(
    estimates: pd.DataFrame,
    *,
    p_true_wb: FloatArray | None = None,
    v_true_wb: FloatArray | None = None,
    q_true_wb: FloatArray | None = None,
    ba_true: FloatArray | None = None,
    bg_true: FloatArray | None = None,
    probability: float = 0.95,
) -> dict[str, NeesResult]:
    """NEES per block of a run's estimates frame, and of all its blocks together (``full``).

    The run folder stores the variances ``var_<name>`` only, so each block's covariance is
    taken diagonal: cross-covariances (e.g. position-velocity) are ignored, and the values
    differ from a NEES with the full P (the replay's ``nees_pv`` column).

    Args:
        estimates: Frame with ``px ..``, ``vx ..``, ``qx qy qz qw``, ``bax ..``, ``bgx ..`` and
            their variances (``var_px`` [m²], ``var_vx`` [m²/s²], ``var_thx`` [rad²] ...).
        p_true_wb: True positions at the estimate stamps [m], shape (N, 3) (NaN rows skipped).
        v_true_wb: True velocities [m/s], shape (N, 3).
        q_true_wb: True attitudes x,y,z,w, shape (N, 4); the error is ``Log(q_true⁻¹ ⊗ q_est)``.
        ba_true: True accelerometer bias [m/s²], shape (N, 3).
        bg_true: True gyro bias [rad/s], shape (N, 3).
        probability: Band probability.

    Returns:
        ``{"p": …, "v": …, "th": …, "ba": …, "bg": …, "full": …}`` for the blocks that have
        both truth and variances; ``full`` stacks them (absent when none has).
    """
    parts: dict[str, tuple[FloatArray, FloatArray]] = {}
    for name, truth in (("p", p_true_wb), ("v", v_true_wb), ("ba", ba_true), ("bg", bg_true)):
        if truth is not None and (block := _block_error(estimates, name, truth)) is not None:
            parts[name] = block
    th_var = [f"var_th{a}" for a in "xyz"]
    if q_true_wb is not None and {"qx", "qy", "qz", "qw", *th_var} <= set(estimates.columns):
        q_est = estimates[["qx", "qy", "qz", "qw"]].to_numpy(dtype=np.float64)
        q_true = np.asarray(q_true_wb, dtype=np.float64)
        ok = np.isfinite(q_true).all(axis=1) & np.isfinite(q_est).all(axis=1)
        error = np.full((len(q_est), 3), np.nan)
        if ok.any():
            error[ok] = attitude_error_rotvec(q_est[ok], q_true[ok])
        parts["th"] = (error, estimates[th_var].to_numpy(dtype=np.float64))
    out = {name: nees(e, var, block=name, probability=probability) for name, (e, var) in parts.items()}
    if parts:
        e_full = np.hstack([e for e, _ in parts.values()])
        var_full = np.hstack([v for _, v in parts.values()])
        out["full"] = nees(e_full, var_full, block="full", probability=probability)
    return out


NEES_COLUMN = "nees_pv"
"""Column of ``states`` that :func:`with_nees` adds."""

_PV_COLUMNS = ["px", "py", "pz", "vx", "vy", "vz"]


def nees_pv(est: Estimates, truth: pd.DataFrame | None, *, filtered: bool = False) -> FloatArray:
    """Position+velocity NEES ``eᵀ P⁻¹ e`` of every online state (6 dof), with the full 6×6 block.

    Args:
        est: Estimates with ``pv_cov`` recorded (``filtered_pv_cov`` for ``filtered``).
        truth: Truth frame, or None.
        filtered: Of the delay-compensated states (``est.filtered``) instead.

    Returns:
        One value per row of ``est.states`` (``est.filtered``), shape (N,): NaN without truth
        at the stamp (or without a recorded covariance), inf where the block is singular.
    """
    if filtered:
        s, cov = (est.filtered, est.filtered_pv_cov) if est.filtered is not None else (est.states[:0], None)
    else:
        s, cov = est.states, est.pv_cov
    out = np.full(len(s), np.nan)
    if truth is None or not len(truth) or cov is None or not set(_PV_COLUMNS) <= set(s.columns) or not len(s):
        return out
    mask, pv = associate_pv(truth, s.index.to_numpy())
    rows = np.flatnonzero(mask)
    out[rows] = block_nees_values(s[_PV_COLUMNS].to_numpy()[rows] - pv, cov[rows])
    return out


_SOLVE_CHUNK = 4096
"""Rows solved at once by :func:`block_nees_values` (a singular block re-solves its chunk row by row)."""


def block_nees_values(error: FloatArray, cov: FloatArray) -> FloatArray:
    """``eᵢᵀ Pᵢ⁻¹ eᵢ`` per row by LU solves (any non-singular block, not only positive definite).

    Args:
        error: Errors, shape (N, k).
        cov: Full covariance blocks, shape (N, k, k).

    Returns:
        Shape (N,): NaN where the error or the block is not finite, inf where the block is singular.
    """
    e = np.asarray(error, dtype=np.float64)
    P = np.asarray(cov, dtype=np.float64)
    out = np.full(len(e), np.nan)
    ok = np.flatnonzero(np.isfinite(e).all(axis=1) & np.isfinite(P).all(axis=(1, 2)))
    for start in range(0, len(ok), _SOLVE_CHUNK):
        rows = ok[start : start + _SOLVE_CHUNK]
        try:
            w = np.linalg.solve(P[rows], e[rows][:, :, None])[:, :, 0]
        except np.linalg.LinAlgError:  # a singular block among them: each on its own
            for k in rows:
                try:
                    out[k] = float(e[k] @ np.linalg.solve(P[k], e[k]))
                except np.linalg.LinAlgError:
                    out[k] = np.inf
            continue
        out[rows] = np.einsum("ij,ij->i", e[rows], w)
    return out


def with_nees(est: Estimates, truth: pd.DataFrame | None) -> Estimates:
    """The estimates with a ``nees_pv`` column appended to ``states`` (NaN without truth), and to
    ``filtered`` when its covariance blocks were recorded."""
    states = est.states.copy(deep=False)  # a new column on a shallow copy: the estimates stay uncopied
    states[NEES_COLUMN] = nees_pv(est, truth)
    filtered = est.filtered
    if filtered is not None and est.filtered_pv_cov is not None:
        filtered = filtered.copy(deep=False)
        filtered[NEES_COLUMN] = nees_pv(est, truth, filtered=True)
    return replace(est, states=states, filtered=filtered)
