"""Figures of a run, each drawn into an axis the caller owns (evo ``plot.traj`` style).

Every ``plot_<thing>(ax, ..., *, label=...) -> None`` adds one run to ``ax`` (call it
again with another run to compare them on one axis), sets units on both axes, a title
saying what is compared and a legend.  Nothing here creates a figure, shows one or
picks a backend: ``report/build.py`` does.

Inputs are the run-folder frames as written today:

- ``estimates``: index ``t_ns``; columns ``px py pz vx vy vz``, optional ``qx qy qz qw``,
  ``bax bay baz``, ``bgx bgy bgz`` and ``var_<name>`` (``var_px``, ``var_thx`` ...);
- ``innovations``: index ``t_ns``; ``t_recv_ns``, ``lag_ns``, ``dim``, ``nu_0..``, ``nis``, ``accepted``;
- truth arrays associated row by row with ``estimates`` (NaN rows outside the truth span are skipped).
"""

from __future__ import annotations

import zlib
from collections.abc import Mapping
from typing import Literal

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.ticker import MaxNLocator
from scipy.stats import norm

from estwork.eval.consistency import WhitenessResult, chi2_band
from estwork.eval.trajectory import attitude_error_rotvec
from estwork.typing import FloatArray, IntArray

__all__ = [
    "FILTER_COLORS",
    "PALETTE",
    "TRUTH_COLOR",
    "filter_color",
    "plot_attitude_error",
    "plot_bias",
    "plot_delay_histogram",
    "plot_innovation_autocorrelation",
    "plot_innovation_histogram",
    "plot_nees",
    "plot_nis",
    "plot_position_error",
    "plot_trajectory",
    "plot_velocity_error",
]

PALETTE: tuple[str, ...] = (
    "#0072B2",  # blue
    "#D55E00",  # vermillion
    "#009E73",  # green
    "#CC79A7",  # purple
    "#E69F00",  # orange
    "#56B4E9",  # sky blue
    "#8C564B",  # brown
    "#7F7F7F",  # grey
)
"""Colour-blind-safe colours (Okabe and Ito 2008, plus two); truth is always black."""

FILTER_COLORS: Mapping[str, str] = {
    "ekf": PALETTE[0],
    "ukf": PALETTE[1],
    "eskf": PALETTE[2],
    "ukf-eskf": PALETTE[3],
    "ekf-nobias": PALETTE[4],
    "ekf-lever": PALETTE[5],
}
"""Fixed colours of the built-in filters, the same in every report."""

TRUTH_COLOR = "black"
"""Colour of the truth in every figure."""

_BAND_ALPHA = 0.2
_AXES = ("x", "y", "z")


def filter_color(name: str) -> str:
    """The colour of a filter, the same in every figure and every report.

    Args:
        name: Filter name (``ekf``, ``eskf`` ...); a run label such as ``eskf/reprocess``
            takes the colour of its filter (the part before ``/``).

    Returns:
        A hex colour: fixed for the built-in filters, otherwise picked from
        :data:`PALETTE` by a stable hash of the name.
    """
    base = name.split("/", 1)[0].strip().lower()
    if base in FILTER_COLORS:
        return FILTER_COLORS[base]
    return PALETTE[zlib.crc32(base.encode()) % len(PALETTE)]


def _color(label: str, color: str | None) -> str:
    return color if color is not None else filter_color(label)


def _time_s(t_ns: IntArray | pd.Index, t0_ns: int | None) -> FloatArray:
    t = np.asarray(t_ns, dtype=np.int64)
    origin = int(t[0]) if t0_ns is None and len(t) else int(t0_ns or 0)
    return (t - origin).astype(np.float64) * 1e-9


def _once(ax: Axes, label: str) -> str:
    """``label`` unless the axis already has an artist with it (a shared band or the truth)."""
    return "_nolegend_" if label in ax.get_legend_handles_labels()[1] else label


def _axis_index(axis: str) -> int:
    if axis not in _AXES:
        msg = f"axis must be one of {_AXES}; got {axis!r}"
        raise ValueError(msg)
    return _AXES.index(axis)


def _column(frame: pd.DataFrame, name: str) -> FloatArray:
    if name not in frame.columns:
        msg = f"estimates have no column {name!r}; have {sorted(frame.columns)}"
        raise ValueError(msg)
    return frame[name].to_numpy(dtype=np.float64)


def _error_with_band(
    ax: Axes,
    t_s: FloatArray,
    error: FloatArray,
    var: FloatArray | None,
    *,
    label: str,
    color: str,
) -> None:
    ax.plot(t_s, error, color=color, lw=0.9, label=label)
    if var is not None:
        sigma3 = 3.0 * np.sqrt(np.clip(var, 0.0, None))
        ax.fill_between(t_s, -sigma3, sigma3, color=color, alpha=_BAND_ALPHA, lw=0, label=f"{label} ±3σ")
    ax.axhline(0.0, color="0.6", lw=0.6, zorder=0)
    ax.set_xlabel("time [s]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize="small")


def _log_limits(ax: Axes, values: FloatArray, lo: float, hi: float) -> None:
    """Log-scale limits around the band and the bulk of the values (start-up transients clipped)."""
    if len(values):
        bottom = min(lo / 3.0, float(np.percentile(values, 0.5)))
        top = max(hi * 3.0, float(np.max(values)) * 1.5)
    else:
        bottom, top = lo / 3.0, hi * 3.0
    ax.set_ylim(max(bottom, hi * 1e-4), top)


def plot_trajectory(
    ax: Axes,
    estimates: pd.DataFrame,
    p_true_wb: FloatArray | None = None,
    *,
    view: Literal["xy", "xz", "yz"] = "xy",
    label: str = "estimate",
    color: str | None = None,
) -> None:
    """Estimated path against the true one, top (``xy``) or side (``xz``, ``yz``) view.

    Args:
        ax: Axis to draw into.
        estimates: Estimates with ``px py pz`` [m].
        p_true_wb: True positions [m], shape (M, 3) (any stamps; drawn once per axis), or None.
        view: Plane to project on: ``xy`` top view, ``xz`` or ``yz`` side views.
        label: Legend label of the estimate (its filter name picks the colour).
        color: Override of the colour.
    """
    if str(view) not in ("xy", "xz", "yz"):  # a caller without type checking may pass any string
        msg = f"view must be 'xy', 'xz' or 'yz'; got {view!r}"
        raise ValueError(msg)
    a, b = view[0], view[1]
    if p_true_wb is not None:
        p_true = np.asarray(p_true_wb, dtype=np.float64)
        ax.plot(
            p_true[:, _axis_index(a)],
            p_true[:, _axis_index(b)],
            color=TRUTH_COLOR,
            ls="--",
            lw=0.8,
            zorder=3,
            label=_once(ax, "truth"),
        )
    ax.plot(
        _column(estimates, f"p{a}"),
        _column(estimates, f"p{b}"),
        color=_color(label, color),
        lw=1.0,
        label=label,
    )
    ax.set_xlabel(f"{a} [m]")
    ax.set_ylabel(f"{b} [m]")
    ax.set_aspect("equal", adjustable="datalim")
    name = {"xy": "top view (x–y)", "xz": "side view (x–z)", "yz": "side view (y–z)"}[view]
    with_truth = "truth" in ax.get_legend_handles_labels()[1]  # drawn now or by an earlier call
    ax.set_title(f"Trajectory: estimate{' vs truth' if with_truth else ''}, {name}")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")


def _state_error(
    ax: Axes,
    estimates: pd.DataFrame,
    truth: FloatArray,
    *,
    prefix: str,
    axis: str,
    quantity: str,
    unit: str,
    label: str,
    color: str | None,
    t0_ns: int | None,
) -> None:
    i = _axis_index(axis)
    error = _column(estimates, f"{prefix}{axis}") - np.asarray(truth, dtype=np.float64)[:, i]
    var_name = f"var_{prefix}{axis}"
    var = estimates[var_name].to_numpy(dtype=np.float64) if var_name in estimates.columns else None
    _error_with_band(ax, _time_s(estimates.index, t0_ns), error, var, label=label, color=_color(label, color))
    ax.set_ylabel(f"{quantity} error {axis} [{unit}]")
    ax.set_title(f"{quantity.capitalize()} error {axis} (estimate − truth) with ±3σ")


def plot_position_error(
    ax: Axes,
    estimates: pd.DataFrame,
    p_true_wb: FloatArray,
    *,
    axis: Literal["x", "y", "z"] = "x",
    label: str = "estimate",
    color: str | None = None,
    t0_ns: int | None = None,
) -> None:
    """Position error of one world axis over time with the filter's ±3σ band (``var_p<axis>``).

    Args:
        ax: Axis to draw into.
        estimates: Estimates with ``px py pz`` [m] and optionally ``var_px ..`` [m²].
        p_true_wb: True positions at the estimate stamps [m], shape (N, 3).
        axis: ``x``, ``y`` or ``z``.
        label: Legend label (its filter name picks the colour).
        color: Override of the colour.
        t0_ns: Time origin [ns]; default the first estimate.
    """
    _state_error(
        ax,
        estimates,
        p_true_wb,
        prefix="p",
        axis=axis,
        quantity="position",
        unit="m",
        label=label,
        color=color,
        t0_ns=t0_ns,
    )


def plot_velocity_error(
    ax: Axes,
    estimates: pd.DataFrame,
    v_true_wb: FloatArray,
    *,
    axis: Literal["x", "y", "z"] = "x",
    label: str = "estimate",
    color: str | None = None,
    t0_ns: int | None = None,
) -> None:
    """Velocity error of one world axis over time with the filter's ±3σ band (``var_v<axis>``).

    Args:
        ax: Axis to draw into.
        estimates: Estimates with ``vx vy vz`` [m/s] and optionally ``var_vx ..`` [m²/s²].
        v_true_wb: True velocities at the estimate stamps [m/s], shape (N, 3).
        axis: ``x``, ``y`` or ``z``.
        label: Legend label (its filter name picks the colour).
        color: Override of the colour.
        t0_ns: Time origin [ns]; default the first estimate.
    """
    _state_error(
        ax,
        estimates,
        v_true_wb,
        prefix="v",
        axis=axis,
        quantity="velocity",
        unit="m/s",
        label=label,
        color=color,
        t0_ns=t0_ns,
    )


def plot_attitude_error(
    ax: Axes,
    estimates: pd.DataFrame,
    q_true_wb: FloatArray,
    *,
    axis: Literal["x", "y", "z"] | None = None,
    label: str = "estimate",
    color: str | None = None,
    t0_ns: int | None = None,
) -> None:
    """Attitude error [deg] over time: its angle, or one body-axis component with ±3σ.

    The error is ``Log(q_true⁻¹ ⊗ q_est)`` in the body frame, the same local
    perturbation as the filters' ``δθ``, so ``var_th<axis>`` [rad²] gives its band.

    Args:
        ax: Axis to draw into.
        estimates: Estimates with ``qx qy qz qw`` and optionally ``var_thx ..`` [rad²].
        q_true_wb: True attitudes at the estimate stamps, x,y,z,w, shape (N, 4).
        axis: None for the error angle; ``x``, ``y`` or ``z`` for that component.
        label: Legend label (its filter name picks the colour).
        color: Override of the colour.
        t0_ns: Time origin [ns]; default the first estimate.
    """
    q_est = np.column_stack([_column(estimates, c) for c in ("qx", "qy", "qz", "qw")])
    q_true = np.asarray(q_true_wb, dtype=np.float64)
    ok = np.isfinite(q_true).all(axis=1) & np.isfinite(q_est).all(axis=1)
    err_deg = np.full((len(q_est), 3), np.nan)
    if ok.any():
        err_deg[ok] = np.degrees(attitude_error_rotvec(q_est[ok], q_true[ok]))
    t_s = _time_s(estimates.index, t0_ns)
    c = _color(label, color)
    if axis is None:
        ax.plot(t_s, np.linalg.norm(err_deg, axis=1), color=c, lw=0.9, label=label)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("attitude error angle [deg]")
        ax.set_title("Attitude error angle ∠(q_true⁻¹ ⊗ q_est)")
        ax.set_ylim(bottom=0.0)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize="small")
        return
    i = _axis_index(axis)
    var_name = f"var_th{axis}"
    var = (
        estimates[var_name].to_numpy(dtype=np.float64) * np.degrees(1.0) ** 2  # rad² → deg²
        if var_name in estimates.columns
        else None
    )
    _error_with_band(ax, t_s, err_deg[:, i], var, label=label, color=c)
    ax.set_ylabel(f"attitude error δθ_{axis} [deg]")
    ax.set_title(f"Attitude error about body {axis} (Log(q_true⁻¹ ⊗ q_est)) with ±3σ")


def plot_bias(
    ax: Axes,
    estimates: pd.DataFrame,
    b_true: FloatArray | None = None,
    *,
    kind: Literal["accel", "gyro"] = "accel",
    axis: Literal["x", "y", "z"] = "x",
    label: str = "estimate",
    color: str | None = None,
    t0_ns: int | None = None,
) -> None:
    """Estimated IMU bias of one axis with its ±3σ band, against the true bias.

    Args:
        ax: Axis to draw into.
        estimates: Estimates with ``bax ..`` [m/s²] or ``bgx ..`` [rad/s] and their ``var_``.
        b_true: True bias at the estimate stamps, shape (N, 3) (accel [m/s²] or gyro
            [rad/s]), or None when the truth has no biases.
        kind: ``accel`` (``ba*``) or ``gyro`` (``bg*``).
        axis: ``x``, ``y`` or ``z``.
        label: Legend label (its filter name picks the colour).
        color: Override of the colour.
        t0_ns: Time origin [ns]; default the first estimate.
    """
    prefix, unit, sensor = ("ba", "m/s²", "accelerometer") if kind == "accel" else ("bg", "rad/s", "gyro")
    t_s = _time_s(estimates.index, t0_ns)
    c = _color(label, color)
    b_est = _column(estimates, f"{prefix}{axis}")
    ax.plot(t_s, b_est, color=c, lw=0.9, label=label)
    var_name = f"var_{prefix}{axis}"
    if var_name in estimates.columns:
        sigma3 = 3.0 * np.sqrt(np.clip(estimates[var_name].to_numpy(dtype=np.float64), 0.0, None))
        ax.fill_between(
            t_s, b_est - sigma3, b_est + sigma3, color=c, alpha=_BAND_ALPHA, lw=0, label=f"{label} ±3σ"
        )
    if b_true is not None:
        truth = np.asarray(b_true, dtype=np.float64)[:, _axis_index(axis)]
        ax.plot(t_s, truth, color=TRUTH_COLOR, ls="--", lw=1.0, zorder=3, label=_once(ax, "truth"))
    ax.set_xlabel("time [s]")
    ax.set_ylabel(f"{sensor} bias {axis} [{unit}]")
    ax.set_title(f"{sensor.capitalize()} bias {axis}: estimate ±3σ vs truth")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")


def plot_nees(
    ax: Axes,
    t_ns: IntArray | pd.Index,
    nees: FloatArray,
    *,
    dof: int,
    label: str = "estimate",
    block: str = "",
    color: str | None = None,
    t0_ns: int | None = None,
) -> None:
    """NEES over time against its two-sided 95 % χ²(dof) band (log scale).

    Args:
        ax: Axis to draw into.
        t_ns: Stamps [ns], shape (N,).
        nees: NEES per stamp (e.g. the ``nees_pv`` column), shape (N,).
        dof: Dimension of the block.
        label: Legend label (its filter name picks the colour).
        block: Block name for the title (``pv``, ``p`` ...).
        color: Override of the colour.
        t0_ns: Time origin [ns]; default the first stamp.
    """
    values = np.asarray(nees, dtype=np.float64)
    t_s = _time_s(t_ns, t0_ns)
    positive = np.isfinite(values) & (values > 0.0)
    lo, hi = chi2_band(dof)
    ax.axhspan(lo, hi, color="0.5", alpha=0.15, lw=0, label=_once(ax, f"95 % band χ²({dof})"))
    ax.axhline(dof, color="0.4", lw=0.8, ls=":", label=_once(ax, f"expected {dof}"))
    ax.plot(t_s[positive], values[positive], color=_color(label, color), lw=0.7, label=label)
    ax.set_yscale("log")
    _log_limits(ax, values[positive], lo, hi)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("NEES [-]")
    what = f" of {block}" if block else ""
    ax.set_title(f"NEES{what} ({dof} dof) against its 95 % χ² band")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize="small")


def plot_nis(
    ax: Axes,
    innovations: pd.DataFrame,
    *,
    label: str = "estimate",
    color: str | None = None,
    t0_ns: int | None = None,
) -> None:
    """NIS over time against the 95 % χ² band of each measurement size; gated ones marked ×.

    Args:
        ax: Axis to draw into.
        innovations: Innovations with ``nis``, ``dim`` and ``accepted``, index ``t_ns``.
        label: Legend label (its filter name picks the colour).
        color: Override of the colour.
        t0_ns: Time origin [ns]; default the first innovation.
    """
    t_s = _time_s(innovations.index, t0_ns)
    values = innovations["nis"].to_numpy(dtype=np.float64)
    dims = innovations["dim"].to_numpy(dtype=np.int64)
    accepted = (
        innovations["accepted"].to_numpy(dtype=bool)
        if "accepted" in innovations.columns
        else np.ones(len(values), bool)
    )
    for k in np.unique(dims):
        lo, hi = chi2_band(int(k))
        ax.axhspan(lo, hi, color="0.5", alpha=0.15, lw=0, label=_once(ax, f"95 % band χ²({int(k)})"))
    c = _color(label, color)
    ax.plot(t_s[accepted], values[accepted], ".", ms=3, color=c, label=label)
    if (~accepted).any():
        ax.plot(t_s[~accepted], values[~accepted], "x", ms=4, color=c, label=f"{label} gated")
    ax.set_yscale("log")
    bands = [chi2_band(int(k)) for k in np.unique(dims)]
    if bands:
        finite = values[np.isfinite(values) & (values > 0.0)]
        _log_limits(ax, finite, min(b[0] for b in bands), max(b[1] for b in bands))
    ax.set_xlabel("time [s]")
    ax.set_ylabel("NIS [-]")
    sizes = ", ".join(str(int(k)) for k in np.unique(dims))
    ax.set_title(f"NIS of the measurements (dim {sizes}) against its 95 % χ² band")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize="small")


def plot_innovation_histogram(
    ax: Axes,
    nu_normalized: FloatArray,
    *,
    label: str = "estimate",
    color: str | None = None,
    bins: int = 50,
) -> None:
    """Histogram of normalised innovations against the standard normal they should follow.

    Args:
        ax: Axis to draw into.
        nu_normalized: Whitened innovations ``L⁻¹ν`` (see
            :func:`estwork.eval.consistency.normalized_innovations`), shape (N,) or (N, k),
            all components pooled; non-finite values are dropped.
        label: Legend label (its filter name picks the colour).
        color: Override of the colour.
        bins: Number of bins.
    """
    values = np.asarray(nu_normalized, dtype=np.float64).ravel()
    values = values[np.isfinite(values)]
    c = _color(label, color)
    ax.hist(
        values,
        bins=bins,
        density=True,
        histtype="stepfilled",
        alpha=0.35,
        color=c,
        label=f"{label} (N={len(values)})",
    )
    ax.hist(values, bins=bins, density=True, histtype="step", color=c, lw=1.0)
    span = max(4.0, float(np.max(np.abs(values))) if len(values) else 4.0)
    x = np.linspace(-span, span, 400)
    ax.plot(x, norm.pdf(x), color=TRUTH_COLOR, lw=1.2, ls="--", label=_once(ax, "expected N(0, 1)"))
    ax.set_xlabel("normalised innovation [σ]")
    ax.set_ylabel("density [1/σ]")
    ax.set_title("Normalised innovations vs the expected standard normal")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize="small")


def plot_innovation_autocorrelation(
    ax: Axes,
    whiteness: WhitenessResult,
    *,
    label: str = "estimate",
    color: str | None = None,
) -> None:
    """Normalised innovation autocorrelation per lag with the ±1.96/√N band of white noise.

    Args:
        ax: Axis to draw into.
        whiteness: Result of :func:`estwork.eval.consistency.innovation_whiteness`.
        label: Legend label (its filter name picks the colour).
        color: Override of the colour.
    """
    c = _color(label, color)
    lags = whiteness.lags.astype(np.float64)
    rho = whiteness.rho
    k = rho.shape[1]
    width = 0.6 / k
    for j in range(k):
        ax.vlines(
            lags + (j - (k - 1) / 2) * width,
            0.0,
            rho[:, j],
            color=c,
            lw=1.4,
            label=label if k == 1 else (f"{label}: components 0..{k - 1}" if j == 0 else "_nolegend_"),
        )
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    band = whiteness.band
    ax.axhspan(-band, band, color="0.5", alpha=0.15, lw=0, label=_once(ax, f"±1.96/√N (N={whiteness.count})"))
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.set_xlabel("lag [samples]")
    ax.set_ylabel("autocorrelation ρ [-]")
    ax.set_title("Innovation autocorrelation vs the white-noise 95 % band")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize="small")


def plot_delay_histogram(
    ax: Axes,
    innovations: pd.DataFrame,
    *,
    label: str = "estimate",
    color: str | None = None,
    bins: int = 40,
) -> None:
    """Histogram of measurement delays ``t_recv − t`` [ms].

    Args:
        ax: Axis to draw into.
        innovations: Innovations with ``t_recv_ns``, index ``t_ns`` (the measurement stamp).
        label: Legend label (its filter name picks the colour).
        color: Override of the colour.
        bins: Number of bins.
    """
    delay_ms = (
        innovations["t_recv_ns"].to_numpy(dtype=np.int64) - innovations.index.to_numpy(dtype=np.int64)
    ) * 1e-6
    c = _color(label, color)
    lo, hi = (float(delay_ms.min()), float(delay_ms.max())) if len(delay_ms) else (0.0, 1.0)
    if hi - lo < 1e-3:  # constant delay: one visible bar around it
        lo, hi = lo - 1.0, hi + 1.0
    ax.hist(
        delay_ms,
        bins=bins,
        range=(lo, hi),
        color=c,
        alpha=0.6,
        label=f"{label} (median {np.median(delay_ms):.1f} ms)",
    )
    ax.set_xlabel("delay t_recv − t [ms]")
    ax.set_ylabel("measurements [-]")
    ax.set_title("Measurement delay (arrival − stamp)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize="small")
