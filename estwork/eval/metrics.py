"""Accuracy and consistency of a replay: RMSE, ATE, NEES and NIS with their chi-square bands."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd
from scipy.stats import chi2

from estwork.eval.consistency import NEES_COLUMN, nees_pv
from estwork.io.truth import associate_truth
from estwork.replay.estimates import Estimates
from estwork.typing import FloatArray

__all__ = ["chi2_band", "metrics", "umeyama"]


def chi2_band(dof: int, probability: float = 0.95) -> tuple[float, float]:
    """Two-sided chi-square band holding ``probability`` of a single ``dof``-dimensional sample."""
    tail = (1.0 - probability) / 2
    return float(chi2.ppf(tail, dof)), float(chi2.ppf(1.0 - tail, dof))


def umeyama(src: FloatArray, dst: FloatArray, *, scale: bool = False) -> tuple[FloatArray, FloatArray, float]:
    """Least-squares ``dst ≈ s R src + t`` (Umeyama 1991).

    Args:
        src: Points, shape (N, 3).
        dst: Points, shape (N, 3).
        scale: Estimate ``s`` (Sim(3)); else ``s = 1`` (SE(3)).

    Returns:
        ``(R (3, 3), t (3,), s)``.
    """
    mu_s, mu_d = src.mean(axis=0), dst.mean(axis=0)
    xs, xd = src - mu_s, dst - mu_d
    cov = xd.T @ xs / len(src)
    U, d, Vt = np.linalg.svd(cov)
    S = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        S[2, 2] = -1
    R = U @ S @ Vt
    s = float(np.trace(np.diag(d) @ S) / (xs**2).sum(axis=1).mean()) if scale else 1.0
    return R, mu_d - s * R @ mu_s, s


def _fraction(values: FloatArray, band: tuple[float, float]) -> float:
    v = values[np.isfinite(values)]
    if not len(v):
        return float("nan")
    return float(np.mean((v >= band[0]) & (v <= band[1])))


def _nees(est: Estimates, truth: pd.DataFrame) -> FloatArray:
    """NEES per online state: from the recorded covariance, else a ``nees_pv`` column already there."""
    if est.pv_cov is not None:
        return nees_pv(est, truth)
    s = est.states
    return s[NEES_COLUMN].to_numpy() if NEES_COLUMN in s.columns else np.array([])


def metrics(est: Estimates, truth: pd.DataFrame | None) -> dict[str, Any]:
    """The ``metrics.json`` of a run (units in the key names; truth keys absent without truth).

    Position and velocity errors are taken at the estimate stamps inside the truth
    span, with the truth interpolated (linear): ``position_rmse_m`` of the online
    estimates, ``position_rmse_filtered_m`` of the delay-compensated ones (reprocess).
    ``ate_m`` is the position RMSE after an SE(3) Umeyama alignment.  NEES is of
    position and velocity (6 dof); NIS of each measurement with its own size; the
    fractions count samples inside the two-sided 95 % chi-square band.
    """
    out: dict[str, Any] = {"filter": est.filter_name, "oosm": est.strategy}
    s = est.states
    if truth is not None and len(truth) and {"px", "vx"} <= set(s.columns) and len(s):
        tr = associate_truth(truth, s.index.to_numpy())
        m = tr.mask
        if m.any():
            p = s[["px", "py", "pz"]].to_numpy()[m]
            v = s[["vx", "vy", "vz"]].to_numpy()[m]
            e_p = p - tr.p_wb
            e_v = v - tr.v_wb
            out["position_rmse_m"] = float(np.sqrt(np.mean(np.sum(e_p**2, axis=1))))
            out["position_rmse_xyz_m"] = [float(x) for x in np.sqrt(np.mean(e_p**2, axis=0))]
            out["velocity_rmse_mps"] = float(np.sqrt(np.mean(np.sum(e_v**2, axis=1))))
            R, t, _ = umeyama(p, tr.p_wb)
            aligned = p @ R.T + t
            out["ate_m"] = float(np.sqrt(np.mean(np.sum((aligned - tr.p_wb) ** 2, axis=1))))
            out["truth_steps"] = int(m.sum())
            nees = _nees(est, truth)
            if np.isfinite(nees).any():
                out["nees_mean"] = float(np.nanmean(nees[np.isfinite(nees)]))
                out["nees_in_band_fraction"] = _fraction(nees, chi2_band(6))
    f = est.filtered
    if truth is not None and len(truth) and f is not None and len(f) and "px" in f.columns:
        tr = associate_truth(truth, f.index.to_numpy())
        if tr.mask.any():
            e_p = f[["px", "py", "pz"]].to_numpy()[tr.mask] - tr.p_wb
            e_v = f[["vx", "vy", "vz"]].to_numpy()[tr.mask] - tr.v_wb
            out["position_rmse_filtered_m"] = float(np.sqrt(np.mean(np.sum(e_p**2, axis=1))))
            out["velocity_rmse_filtered_mps"] = float(np.sqrt(np.mean(np.sum(e_v**2, axis=1))))
    inn = est.innovations
    if len(inn):
        nis = inn["nis"].to_numpy()
        finite = np.isfinite(nis)
        out["nis_mean"] = float(nis[finite].mean()) if finite.any() else float("nan")
        inside = [
            _fraction(nis[(inn["dim"] == k).to_numpy()], chi2_band(int(k))) for k in np.unique(inn["dim"])
        ]
        counts = [int((inn["dim"] == k).sum()) for k in np.unique(inn["dim"])]
        out["nis_in_band_fraction"] = float(np.average(inside, weights=counts))
        out["measurement_lag_median_s"] = float(np.median(inn["lag_ns"].to_numpy()) * 1e-9)
    out |= est.stats.as_dict()
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in out.items()}
