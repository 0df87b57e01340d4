"""Accuracy and consistency of a replay: the one function that makes a run's ``metrics.json``.

:func:`metrics` scores the online estimates (what a controller had at each IMU step) and,
where the strategy produced them (``reprocess``), the delay-compensated ones: every
accuracy and NEES key then has a ``_filtered`` twin (:func:`filtered_key`:
``position_rmse_m`` → ``position_rmse_filtered_m``, ``nees_mean`` → ``nees_mean_filtered``).
Innovation keys (NIS, whiteness) and counts describe the replay itself and have no twin.
"""

from __future__ import annotations

import contextlib
import math
from typing import Any

import numpy as np
import pandas as pd

from estwork.errors import DataError
from estwork.eval.align import umeyama_alignment
from estwork.eval.consistency import (
    NEES_COLUMN,
    block_nees_values,
    chi2_band,
    innovation_whiteness,
    nees,
    state_nees,
)
from estwork.eval.trajectory import ate, attitude_rmse, rpe, vector_rmse
from estwork.io.truth import associate_truth
from estwork.replay.estimates import Estimates
from estwork.typing import FloatArray

__all__ = [
    "RPE_WINDOW_S",
    "UNIT_SUFFIXES",
    "chi2_band",
    "filtered_key",
    "metrics",
    "truth_at_estimates",
    "umeyama",
]

UNIT_SUFFIXES: tuple[str, ...] = ("_mps2", "_radps", "_mps", "_deg", "_m", "_s")
"""Unit suffixes of metric keys; :func:`filtered_key` puts ``_filtered`` before them."""

RPE_WINDOW_S = 1.0
"""Window of the relative pose error in ``metrics.json`` [s]."""

_TRUTH_COLUMNS = ("px", "py", "pz", "vx", "vy", "vz", "qx", "qy", "qz", "qw")
_BIAS_COLUMNS = ("bax", "bay", "baz", "bgx", "bgy", "bgz")


def filtered_key(key: str) -> str:
    """The ``_filtered`` twin of a metric key: before its unit suffix, else at the end.

    Args:
        key: An online metric key (``position_rmse_m``, ``nees_mean``).

    Returns:
        The key of the same metric of the delay-compensated estimates.
    """
    for unit in UNIT_SUFFIXES:
        if key.endswith(unit):
            return f"{key[: -len(unit)]}_filtered{unit}"
    return f"{key}_filtered"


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


def truth_at_estimates(truth: pd.DataFrame, t_ns: FloatArray | pd.Index) -> pd.DataFrame:
    """Truth associated with estimate stamps (linear p, v, biases; slerp attitude).

    Args:
        truth: Truth frame (DESIGN §2).
        t_ns: Estimate stamps [ns], shape (N,).

    Returns:
        Index ``t_ns`` (the given stamps); ``px py pz`` [m], ``vx vy vz`` [m/s],
        ``qx qy qz qw`` and, when the truth has them, ``bax … baz`` [m/s²], ``bgx … bgz``
        [rad/s]; NaN rows at stamps outside the truth span.
    """
    t = np.asarray(t_ns, dtype=np.int64)
    tr = associate_truth(truth, t)
    parts = [tr.p_wb, tr.v_wb, tr.q_wb]
    names = list(_TRUTH_COLUMNS)
    if tr.b_a is not None and tr.b_g is not None:
        parts += [tr.b_a, tr.b_g]
        names += list(_BIAS_COLUMNS)
    values = np.full((len(t), len(names)), np.nan)
    if tr.mask.any():
        values[tr.mask] = np.hstack(parts)
    return pd.DataFrame(values, columns=names, index=pd.Index(t, name="t_ns"))


def _fraction(values: FloatArray, band: tuple[float, float]) -> float:
    v = values[np.isfinite(values)]
    if not len(v):
        return float("nan")
    return float(np.mean((v >= band[0]) & (v <= band[1])))


def _nees(est: Estimates, at: pd.DataFrame, *, filtered: bool = False) -> FloatArray | None:
    """Full 6×6 p/v NEES per online (``filtered``: compensated) state: from the recorded
    covariance and the truth at the states' stamps ``at`` (:func:`truth_at_estimates`), else a
    ``nees_pv`` column already there; None when neither is."""
    cov, s = (est.filtered_pv_cov, est.filtered) if filtered else (est.pv_cov, est.states)
    if s is None:
        return None
    if cov is not None:
        x = _cols(s, _PV_NAMES)
        return None if x is None else block_nees_values(x - at[list(_PV_NAMES)].to_numpy(), cov)
    return s[NEES_COLUMN].to_numpy() if NEES_COLUMN in s.columns else None


_PV_NAMES = ("px", "py", "pz", "vx", "vy", "vz")


def _cols(frame: pd.DataFrame, names: tuple[str, ...]) -> FloatArray | None:
    return frame[list(names)].to_numpy(dtype=np.float64) if set(names) <= set(frame.columns) else None


def _accuracy(states: pd.DataFrame, at: pd.DataFrame) -> dict[str, Any]:
    """RMSE (p, v, attitude, biases), ATE, RPE and diagonal NEES per block of one estimates frame.

    Args:
        states: Estimates (online or compensated), index ``t_ns``.
        at: :func:`truth_at_estimates` at the same stamps.
    """
    out: dict[str, Any] = {}
    m = np.isfinite(at["px"].to_numpy())
    if not m.any() or not {"px", "vx"} <= set(states.columns):
        return out
    s, tr = states[m], at[m]
    p, p_t = s[["px", "py", "pz"]].to_numpy(), tr[["px", "py", "pz"]].to_numpy()
    v, v_t = s[["vx", "vy", "vz"]].to_numpy(), tr[["vx", "vy", "vz"]].to_numpy()
    out |= vector_rmse(p - p_t).as_dict("position", "m")
    out |= vector_rmse(v - v_t).as_dict("velocity", "mps")
    q, q_t = _cols(s, ("qx", "qy", "qz", "qw")), tr[["qx", "qy", "qz", "qw"]].to_numpy()
    if q is not None:
        out |= attitude_rmse(q, q_t).as_dict("attitude", "deg")
    if (b := _cols(s, ("bax", "bay", "baz"))) is not None and "bax" in tr.columns:
        out |= vector_rmse(b - tr[["bax", "bay", "baz"]].to_numpy()).as_dict("bias_accel", "mps2")
    if (b := _cols(s, ("bgx", "bgy", "bgz"))) is not None and "bgx" in tr.columns:
        out |= vector_rmse(b - tr[["bgx", "bgy", "bgz"]].to_numpy()).as_dict("bias_gyro", "radps")
    try:
        result = ate(p, p_t, "se3")
        out["ate_m"] = result.stats.rmse
        out |= result.as_dict()
    except DataError:  # too few or collinear positions: no rotation to fit
        out["ate_m"] = float("nan")
    if q is not None:
        with contextlib.suppress(DataError):  # the run is shorter than one window
            out |= rpe(s.index.to_numpy(), p, q, p_t, q_t, delta=RPE_WINDOW_S, unit="s").as_dict()
    blocks = state_nees(
        s,
        p_true_wb=p_t,
        v_true_wb=v_t,
        q_true_wb=q_t,
        ba_true=tr[["bax", "bay", "baz"]].to_numpy() if "bax" in tr.columns else None,
        bg_true=tr[["bgx", "bgy", "bgz"]].to_numpy() if "bgx" in tr.columns else None,
    )
    for block in blocks.values():
        out |= block.as_dict()
    out["truth_steps"] = int(m.sum())
    return out


def _pv_nees_diagonal(states: pd.DataFrame, at: pd.DataFrame) -> dict[str, Any]:
    """``nees_mean``/``nees_in_band_fraction`` of p and v with the diagonal variances (6 dof): for
    compensated states whose covariance blocks were not recorded."""
    x = _cols(states, _PV_NAMES)
    var = _cols(states, tuple(f"var_{n}" for n in _PV_NAMES))
    if x is None or var is None:
        return {}
    try:
        result = nees(x - at[list(_PV_NAMES)].to_numpy(), var, block="pv")
    except DataError:
        return {}
    return {"nees_mean": result.mean, "nees_in_band_fraction": result.fraction_in_band}


def _pv_nees(values: FloatArray | None) -> dict[str, Any]:
    """``nees_mean`` and ``nees_in_band_fraction`` of per-state p/v NEES values (6 dof)."""
    if values is None or not np.isfinite(values).any():
        return {}
    return {
        "nees_mean": float(np.mean(values[np.isfinite(values)])),
        "nees_in_band_fraction": _fraction(values, chi2_band(6)),
    }


def _innovation_metrics(inn: pd.DataFrame) -> dict[str, Any]:
    """NIS with its band fraction, the measurement lag and the whiteness of the innovations."""
    out: dict[str, Any] = {}
    if not len(inn):
        return out
    nis = inn["nis"].to_numpy(dtype=np.float64)
    finite = np.isfinite(nis)
    out["nis_mean"] = float(nis[finite].mean()) if finite.any() else float("nan")
    dims = inn["dim"].to_numpy()
    sizes = np.unique(dims)
    inside = [_fraction(nis[dims == k], chi2_band(int(k))) for k in sizes]
    out["nis_in_band_fraction"] = float(np.average(inside, weights=[int((dims == k).sum()) for k in sizes]))
    out["measurement_lag_median_s"] = float(np.median(inn["lag_ns"].to_numpy()) * 1e-9)
    # whiteness of the commonest measurement size, components scaled by √diag(S) when recorded
    k = int(sizes[np.argmax([(dims == d).sum() for d in sizes])])
    rows = (dims == k) & (inn["accepted"].to_numpy(dtype=bool) if "accepted" in inn.columns else True)
    nu_cols = [f"nu_{j}" for j in range(k)]
    if not set(nu_cols) <= set(inn.columns) or rows.sum() < 3:
        return out
    nu = inn.loc[rows, nu_cols].to_numpy(dtype=np.float64)
    var_cols = [f"var_nu_{j}" for j in range(k)]
    if set(var_cols) <= set(inn.columns):
        nu = nu / np.sqrt(inn.loc[rows, var_cols].to_numpy(dtype=np.float64))
    nu = nu[np.isfinite(nu).all(axis=1)]
    with contextlib.suppress(DataError):  # too short or a constant component
        out |= innovation_whiteness(nu).as_dict()
    return out


def _sensor_metrics(est: Estimates) -> dict[str, Any]:
    """Per pose sensor, for a replay of several: ``sensor<i>_topic``, ``sensor<i>_updates_applied``,
    ``sensor<i>_nis_mean`` and ``sensor<i>_nis_in_band_fraction`` (i = 0 for the first ``--pose-topic``)."""
    inn = est.innovations
    names = est.sensor_names
    if len(names) < 2 or "sensor" not in inn.columns:
        return {}
    out: dict[str, Any] = {}
    which = inn["sensor"].to_numpy()
    for i, name in enumerate(names):
        rows = inn[which == i]
        out[f"sensor{i}_topic"] = name
        out[f"sensor{i}_updates_applied"] = int(rows["accepted"].to_numpy(dtype=bool).sum())
        mine = _innovation_metrics(rows) if len(rows) else {}
        out[f"sensor{i}_nis_mean"] = mine.get("nis_mean", float("nan"))
        out[f"sensor{i}_nis_in_band_fraction"] = mine.get("nis_in_band_fraction", float("nan"))
    return out


def metrics(est: Estimates, truth: pd.DataFrame | None) -> dict[str, Any]:
    """The ``metrics.json`` of a run (units in the key names; truth keys absent without truth).

    Errors are taken at the estimate stamps inside the truth span, truth interpolated
    (:func:`truth_at_estimates`).  Online keys: ``position_rmse_m`` (norm) and
    ``position_rmse_xyz_m`` (per axis), likewise ``velocity_*_mps``, ``attitude_*_deg``
    (filters with attitude), ``bias_accel_*_mps2`` and ``bias_gyro_*_radps`` (truth with
    biases); ``ate_m`` (SE(3)-aligned, = ``ate_se3_rmse_m``) with ``ate_se3_*`` statistics;
    ``rpe_1s_trans_*_m`` and ``rpe_1s_rot_*_deg``; ``nees_mean`` and
    ``nees_in_band_fraction`` of position+velocity (6 dof, the full covariance block when
    recorded) and ``nees_<block>_*`` per block (``p v th ba bg full``, diagonal
    variances); ``nis_mean``, ``nis_in_band_fraction``, ``innovation_acf_*`` (whiteness), and
    per pose sensor of a multi-sensor replay ``sensor<i>_nis_mean`` … (:func:`_sensor_metrics`);
    the replay stats (``updates_applied`` … ``wall_s``, ``imu_steps_per_s``) and ``backend_used``
    (the backend that ran the loop, ``auto`` resolved; absent for a closed-loop flight).  With
    compensated estimates every truth key has its :func:`filtered_key` twin
    (``nees_mean_filtered`` with the full 6×6 block as online; the diagonal variances only
    for compensated states whose blocks were not recorded).  Fractions count samples inside
    the two-sided 95 % χ² band.
    """
    out: dict[str, Any] = {"filter": est.filter_name, "oosm": est.strategy}
    if est.backend:
        out["backend_used"] = est.backend  # what ran: ``auto`` resolved
    s = est.states
    has_truth = truth is not None and len(truth) > 0
    at = None
    if has_truth and truth is not None and len(s):
        at = truth_at_estimates(truth, s.index)
        out |= _accuracy(s, at)
        if "position_rmse_m" in out:
            out |= _pv_nees(_nees(est, at))
    f = est.filtered
    if has_truth and truth is not None and f is not None and len(f):
        if at is None or not f.index.equals(s.index):  # the compensated states share the online stamps
            at = truth_at_estimates(truth, f.index)
        twin = _accuracy(f, at)
        if twin:
            full = _nees(est, at, filtered=True)
            twin |= _pv_nees(full) if full is not None else _pv_nees_diagonal(f, at)
        out |= {filtered_key(k): v for k, v in twin.items()}
    out |= _innovation_metrics(est.innovations)
    out |= _sensor_metrics(est)
    out |= est.stats.as_dict()
    return {k: _finite(v) for k, v in out.items()}


def _finite(value: Any) -> Any:
    """JSON-safe: non-finite floats become None (also inside lists)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, list):
        return [_finite(v) for v in value]
    return value
