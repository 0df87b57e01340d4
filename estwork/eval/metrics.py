"""Accuracy and consistency of a replay: RMSE, ATE, NEES and NIS with their chi-square bands."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from estwork.errors import DataError
from estwork.eval.align import umeyama_alignment
from estwork.eval.consistency import NEES_COLUMN, chi2_band, nees_pv
from estwork.eval.trajectory import ate, vector_rmse
from estwork.io.truth import associate_truth
from estwork.replay.estimates import Estimates
from estwork.typing import FloatArray

__all__ = ["chi2_band", "metrics", "umeyama"]


def umeyama(src: FloatArray, dst: FloatArray, *, scale: bool = False) -> tuple[FloatArray, FloatArray, float]:
    """Least-squares ``dst ≈ s R src + t`` (Umeyama 1991).

    Args:
        src: Points, shape (N, 3).
        dst: Points, shape (N, 3).
        scale: Estimate ``s`` (Sim(3)); else ``s = 1`` (SE(3)).

    Returns:
        ``(R (3, 3), t (3,), s)``; see :func:`estwork.eval.align.umeyama_alignment`.

    Raises:
        DataError: Fewer than three, non-finite, identical or collinear points.
    """
    T = umeyama_alignment(src, dst, with_scale=scale)
    return T.R, T.t, T.s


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
            out |= vector_rmse(p - tr.p_wb).as_dict("position", "m")
            out["velocity_rmse_mps"] = vector_rmse(v - tr.v_wb).norm
            try:
                out["ate_m"] = ate(p, tr.p_wb, "se3").stats.rmse
            except DataError:  # too few or collinear positions: no rotation to fit
                out["ate_m"] = float("nan")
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
            out["position_rmse_filtered_m"] = vector_rmse(e_p).norm
            out["velocity_rmse_filtered_mps"] = vector_rmse(e_v).norm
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
