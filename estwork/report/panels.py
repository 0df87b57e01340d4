"""The figures of a report, drawn with :mod:`estwork.report.figures` and rendered to PNG.

Each panel function returns ``{name: png_bytes}``; :mod:`estwork.report.build` writes them.
Only this module and ``build`` create matplotlib figures; both force the ``Agg`` backend.
"""

from __future__ import annotations

import io
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from estwork.errors import DataError
from estwork.eval.consistency import NEES_COLUMN, innovation_whiteness
from estwork.replay.rundir import RunFolder
from estwork.report import figures as fg
from estwork.typing import FloatArray

__all__ = [
    "COMPACT",
    "DPI",
    "FIGURES",
    "MAX_POINTS",
    "STRATEGY_HATCH",
    "RenderedFigure",
    "comparison_bars",
    "figure_png",
    "grid_point_text",
    "log_name",
    "param_text",
    "run_figures",
    "run_params",
    "varying_params",
]

DPI = 80
"""Resolution of the PNGs [dots per inch]."""

COMPENSATED_COLOR = fg.PALETTE[7]
"""Colour of the delay-compensated estimate next to the online one (in its filter's colour)."""

MAX_POINTS = 800
"""Time series are thinned to at most this many points per line (the figures stay light)."""

COMPACT = frozenset({"trajectory", "position_error", "nees", "nis", "innovation_histogram"})
"""Figures of each run's section in a report of several runs (all figures for a single run)."""

_AXES = ("x", "y", "z")


def _thin(frame: pd.DataFrame) -> pd.DataFrame:
    """Every k-th row so that at most :data:`MAX_POINTS` remain (first and last kept)."""
    n = len(frame)
    if n <= MAX_POINTS:
        return frame
    rows = np.unique(np.r_[np.linspace(0, n - 1, MAX_POINTS).astype(np.int64), n - 1])
    return frame.iloc[rows]


@dataclass(frozen=True, slots=True)
class RenderedFigure:
    """One rendered figure.

    Attributes:
        name: File stem (``position_error``).
        caption: What the figure shows, for the report text.
        png: PNG bytes.
    """

    name: str
    caption: str
    png: bytes


def figure_png(fig: Figure, *, tight: bool = True) -> bytes:
    """``fig`` as a PNG at :data:`DPI` with a 256-colour palette, and closed.

    Line plots have few colours: the palette (median cut, through Pillow, which matplotlib
    itself needs) looks the same and makes the file about a third of its RGBA size, which
    keeps reports of many runs small.

    Args:
        fig: The figure.
        tight: Apply ``tight_layout`` first (False: the caller laid it out).
    """
    from PIL import Image

    buf = io.BytesIO()
    if tight:
        fig.tight_layout()
    fig.savefig(buf, format="png", dpi=DPI)
    plt.close(fig)
    buf.seek(0)
    with Image.open(buf) as image:
        palette = image.convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT)
    out = io.BytesIO()
    palette.save(out, format="PNG", optimize=True)
    return out.getvalue()


_png = figure_png


def _rows(n: int, height_in: float = 2.1) -> tuple[Figure, list[Axes]]:
    fig, axes = plt.subplots(n, 1, figsize=(8.0, height_in * n + 0.4), squeeze=False)
    return fig, [a for row in axes for a in row]


def _truth(run: RunFolder, frame: pd.DataFrame, cols: Sequence[str]) -> FloatArray | None:
    """Truth columns at the rows of ``frame`` (NaN where none), or None without them."""
    at = run.truth_at
    if at is None or not set(cols) <= set(at.columns):
        return None
    return at.reindex(frame.index)[list(cols)].to_numpy(dtype=np.float64)


def _frames(run: RunFolder) -> list[tuple[str, pd.DataFrame, str | None]]:
    """(label, estimates, colour override): online first, compensated second when present."""
    out: list[tuple[str, pd.DataFrame, str | None]] = [(f"{run.label} online", _thin(run.states), None)]
    if run.filtered is not None and len(run.filtered):
        out.append((f"{run.label} compensated", _thin(run.filtered), COMPENSATED_COLOR))
    return out


def _vector_error(
    run: RunFolder,
    plot: Callable[..., None],
    cols: tuple[str, str, str],
    t0_ns: int,
) -> bytes | None:
    fig, axes = _rows(3)
    drawn = False
    for label, frame, color in _frames(run):
        truth = _truth(run, frame, cols)
        if truth is None or not set(cols) <= set(frame.columns):
            continue
        for ax, axis in zip(axes, _AXES, strict=True):
            plot(ax, frame, truth, axis=axis, label=label, color=color, t0_ns=t0_ns)
        drawn = True
    if not drawn:
        plt.close(fig)
        return None
    return _png(fig)


def _bias(run: RunFolder, kind: str, t0_ns: int) -> bytes | None:
    prefix = "ba" if kind == "accel" else "bg"
    cols = (f"{prefix}x", f"{prefix}y", f"{prefix}z")
    if not set(cols) <= set(run.states.columns):
        return None
    fig, axes = _rows(3)
    for label, frame, color in _frames(run):
        truth = _truth(run, frame, cols)
        for ax, axis in zip(axes, _AXES, strict=True):
            fg.plot_bias(ax, frame, truth, kind=kind, axis=axis, label=label, color=color, t0_ns=t0_ns)  # type: ignore[arg-type]
    return _png(fig)


def _normalized_innovations(inn: pd.DataFrame) -> FloatArray | None:
    """``ν / √diag(S)`` of the accepted updates of the commonest size, shape (N, k), or None."""
    if not len(inn):
        return None
    dims = inn["dim"].to_numpy()
    sizes, counts = np.unique(dims, return_counts=True)
    k = int(sizes[np.argmax(counts)])
    rows = dims == k
    if "accepted" in inn.columns:
        rows &= inn["accepted"].to_numpy(dtype=bool)
    nu = inn.loc[rows, [f"nu_{j}" for j in range(k)]].to_numpy(dtype=np.float64)
    var_cols = [f"var_nu_{j}" for j in range(k)]
    if not set(var_cols) <= set(inn.columns):
        return None
    out = nu / np.sqrt(inn.loc[rows, var_cols].to_numpy(dtype=np.float64))
    out = out[np.isfinite(out).all(axis=1)]
    return out if len(out) >= 3 else None


def _trajectory(run: RunFolder, t0_ns: int) -> RenderedFigure | None:
    del t0_ns
    p_true = _truth(run, _thin(run.states), ("px", "py", "pz"))
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10.0, 4.2))
    for lab, frame, color in _frames(run):
        fg.plot_trajectory(ax1, frame, p_true, view="xy", label=lab, color=color)
        fg.plot_trajectory(ax2, frame, p_true, view="xz", label=lab, color=color)
        p_true = None  # the truth is drawn once
    cap = f"{run.label}: estimated path (online, compensated) against the truth, top and side views [m]."
    return RenderedFigure("trajectory", cap, _png(fig))


def _position_error(run: RunFolder, t0_ns: int) -> RenderedFigure | None:
    png = _vector_error(run, fg.plot_position_error, ("px", "py", "pz"), t0_ns)
    cap = (
        f"{run.label}: position error per world axis [m] with the filter's ±3σ band, online and compensated."
    )
    return None if png is None else RenderedFigure("position_error", cap, png)


def _velocity_error(run: RunFolder, t0_ns: int) -> RenderedFigure | None:
    png = _vector_error(run, fg.plot_velocity_error, ("vx", "vy", "vz"), t0_ns)
    cap = f"{run.label}: velocity error per world axis [m/s] with the ±3σ band, online and compensated."
    return None if png is None else RenderedFigure("velocity_error", cap, png)


def _attitude_error(run: RunFolder, t0_ns: int) -> RenderedFigure | None:
    if not {"qx", "qy", "qz", "qw"} <= set(run.states.columns) or run.truth_at is None:
        return None
    fig, axes = _rows(4)
    for lab, frame, color in _frames(run):
        q_true = _truth(run, frame, ("qx", "qy", "qz", "qw"))
        if q_true is None:
            continue
        fg.plot_attitude_error(axes[0], frame, q_true, label=lab, color=color, t0_ns=t0_ns)
        for ax, axis in zip(axes[1:], _AXES, strict=True):
            fg.plot_attitude_error(ax, frame, q_true, axis=axis, label=lab, color=color, t0_ns=t0_ns)  # type: ignore[arg-type]
    cap = f"{run.label}: attitude error angle and per body axis [deg] with ±3σ, online and compensated."
    return RenderedFigure("attitude_error", cap, _png(fig))


def _bias_figure(kind: str) -> Callable[[RunFolder, int], RenderedFigure | None]:
    unit = "m/s²" if kind == "accel" else "rad/s"

    def draw(run: RunFolder, t0_ns: int) -> RenderedFigure | None:
        png = _bias(run, kind, t0_ns)
        cap = f"{run.label}: estimated {kind} bias [{unit}] with ±3σ against the true bias."
        return None if png is None else RenderedFigure(f"bias_{kind}", cap, png)

    return draw


def _nees(run: RunFolder, t0_ns: int) -> RenderedFigure | None:
    s = _thin(run.states)
    if NEES_COLUMN not in s.columns or not np.isfinite(s[NEES_COLUMN].to_numpy()).any():
        return None
    fig, axes = _rows(1, 3.0)
    fg.plot_nees(
        axes[0], s.index, s[NEES_COLUMN].to_numpy(), dof=6, label=run.label, block="p, v", t0_ns=t0_ns
    )
    cap = f"{run.label}: NEES of position and velocity (6 dof, online) against its 95 % χ² band."
    return RenderedFigure("nees", cap, _png(fig))


def _nis(run: RunFolder, t0_ns: int) -> RenderedFigure | None:
    if not len(run.innovations):
        return None
    fig, axes = _rows(1, 3.0)
    fg.plot_nis(axes[0], run.innovations, label=run.label, t0_ns=t0_ns)
    cap = f"{run.label}: NIS of every update against its 95 % χ² band (× = gated)."
    return RenderedFigure("nis", cap, _png(fig))


def _delay(run: RunFolder, t0_ns: int) -> RenderedFigure | None:
    del t0_ns
    if not len(run.innovations):
        return None
    fig, axes = _rows(1, 3.0)
    fg.plot_delay_histogram(axes[0], run.innovations, label=run.label)
    return RenderedFigure("delay", f"{run.label}: measurement delay, arrival minus stamp [ms].", _png(fig))


def _innovation_histogram(run: RunFolder, t0_ns: int) -> RenderedFigure | None:
    del t0_ns
    nu = _normalized_innovations(run.innovations)
    if nu is None:
        return None
    fig, axes = _rows(1, 3.0)
    fg.plot_innovation_histogram(axes[0], nu, label=run.label)
    cap = f"{run.label}: innovations scaled by √diag(S), all components, against the standard normal."
    return RenderedFigure("innovation_histogram", cap, _png(fig))


def _innovation_autocorrelation(run: RunFolder, t0_ns: int) -> RenderedFigure | None:
    del t0_ns
    nu = _normalized_innovations(run.innovations)
    if nu is None:
        return None
    try:
        white = innovation_whiteness(nu)
    except DataError:  # a constant component: nothing to correlate
        return None
    fig, axes = _rows(1, 3.0)
    fg.plot_innovation_autocorrelation(axes[0], white, label=run.label)
    cap = f"{run.label}: autocorrelation of the scaled innovations per component, with the white-noise band."
    return RenderedFigure("innovation_autocorrelation", cap, _png(fig))


FIGURES: dict[str, Callable[[RunFolder, int], RenderedFigure | None]] = {
    "trajectory": _trajectory,
    "position_error": _position_error,
    "velocity_error": _velocity_error,
    "attitude_error": _attitude_error,
    "bias_accel": _bias_figure("accel"),
    "bias_gyro": _bias_figure("gyro"),
    "nees": _nees,
    "nis": _nis,
    "innovation_histogram": _innovation_histogram,
    "innovation_autocorrelation": _innovation_autocorrelation,
    "delay": _delay,
}
"""Every per-run figure by name (the order of the report); each returns None where the data lacks it."""


def run_figures(run: RunFolder, *, only: frozenset[str] | None = None) -> list[RenderedFigure]:
    """The figures of one run: trajectory, errors with ±3σ, biases, NEES, NIS, innovations, delay.

    Args:
        run: A run folder.
        only: Names of :data:`FIGURES` to draw (e.g. :data:`COMPACT`); None draws all.

    Returns:
        The figures that the run's data allows (e.g. attitude only for filters with one).
    """
    t0_ns = int(run.states.index[0]) if len(run.states) else 0
    out = []
    for name, draw in FIGURES.items():
        if only is None or name in only:
            fig = draw(run, t0_ns)
            if fig is not None:
                out.append(fig)
    return out


STRATEGY_HATCH: dict[str, str | None] = {
    "naive": None,
    "drop": "..",
    "reprocess": "//",
    "horizon": "\\\\",
    "larsen": "xx",
    "retrodict": "--",
}
"""The hatch of each delay strategy's bars in :func:`comparison_bars` (none: plain)."""

_HATCH_NAMES: dict[str | None, str] = {
    None: "plain",
    "..": "dotted",
    "//": "hatched /",
    "\\\\": "hatched \\",
    "xx": "cross-hatched",
    "--": "striped",
}


_SHOWN_APART = ("log", "filter", "oosm")
"""Job parameters that a report shows in columns of their own (log, and the run's label)."""


def run_params(run: RunFolder) -> dict[str, Any]:
    """What a compare set for this job beside its log, filter and strategy: tuning file, grid values.

    Args:
        run: A run folder.

    Returns:
        The ``[params]`` of its ``config.toml`` (``config``, one key per grid axis: the value
        or ``<key>.scale`` factor, and the scaled ``<key>``) without ``log``, ``filter`` and
        ``oosm``; empty for a run of ``estwork replay``.
    """
    params = run.config.get("params")
    if not isinstance(params, dict):
        return {}
    return {str(k): v for k, v in params.items() if k not in _SHOWN_APART}


def varying_params(runs: Sequence[RunFolder]) -> list[str]:
    """The :func:`run_params` keys whose value differs between the runs, in first-seen order.

    A key some runs lack counts as differing; a key every run has with one value (one tuning,
    a grid axis of one value) is left out.
    """
    keys: dict[str, None] = {}
    for run in runs:
        keys.update(dict.fromkeys(run_params(run)))
    return [k for k in keys if len({json.dumps(run_params(r).get(k), sort_keys=True) for r in runs}) > 1]


def param_text(value: Any) -> str:
    """A parameter value as a report shows it: numbers to 4 significant digits, lists bracketed."""
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list):
        return "[" + ", ".join(param_text(v) for v in value) + "]"
    return "—" if value is None else str(value)


def grid_point_text(run: RunFolder, keys: Sequence[str]) -> str:
    """``key = value, ...`` of ``keys`` for this run (``""`` without keys), e.g. for its heading."""
    params = run_params(run)
    return ", ".join(f"{k} = {param_text(params.get(k))}" for k in keys)


def _point_keys(runs: Sequence[RunFolder]) -> list[str]:
    """The varying parameters that tell grid points apart: a scale axis by its factor alone (the
    scaled value it gives differs between filters, whose tunings start from different values)."""
    varying = varying_params(runs)
    return [k for k in varying if f"{k}.scale" not in varying]


def _order_key(value: Any) -> tuple[int, float, str]:
    """Numbers by value, then anything else by its text."""
    if isinstance(value, int | float) and not isinstance(value, bool):
        return (0, float(value), "")
    return (1, 0.0, json.dumps(value, sort_keys=True))


@dataclass(frozen=True, slots=True)
class _BarGroups:
    """Where each run's bar goes: a group per log and grid point, a bar per ``filter/oosm``.

    Attributes:
        groups: ``(log, grid point values)`` of each group, in x order.
        labels: Run labels (``filter/oosm``), the bars of each group in order.
        runs: The run of each ``(group index, label)``.
        point_keys: The parameters a grid point is made of (empty: one group per log).
    """

    groups: list[tuple[str, tuple[str, ...]]]
    labels: list[str]
    runs: dict[tuple[int, str], RunFolder]
    point_keys: list[str]


def _bar_groups(runs: Sequence[RunFolder]) -> _BarGroups:
    keys = _point_keys(runs)

    def place(run: RunFolder) -> tuple[str, tuple[Any, ...]]:
        params = run_params(run)
        return log_name(run), tuple(params.get(k) for k in keys)

    places = {json.dumps(place(r), sort_keys=True): place(r) for r in runs}
    ordered = sorted(places.values(), key=lambda p: (p[0], tuple(_order_key(v) for v in p[1])))
    index = {json.dumps(p, sort_keys=True): i for i, p in enumerate(ordered)}
    placed = {(index[json.dumps(place(r), sort_keys=True)], r.label): r for r in runs}
    groups = [(log, tuple(param_text(v) for v in point)) for log, point in ordered]
    return _BarGroups(groups, sorted({r.label for r in runs}), placed, keys)


def _group_ticks(bars: _BarGroups) -> list[str]:
    """Tick text of each group: its grid values, under the log's name when there are several logs."""
    several = len({log for log, _ in bars.groups}) > 1
    out = []
    for log, point in bars.groups:
        lines = ([log] if several or not point else []) + ([", ".join(point)] if point else [])
        out.append("\n".join(lines))
    return out


def comparison_bars(runs: Sequence[RunFolder], keys: Sequence[tuple[str, str]]) -> list[RenderedFigure]:
    """Grouped bar charts in one figure: a panel per metric, a group per log and grid point, a bar per run.

    Runs of a compare over a grid (or over several tunings) are grouped by the parameters
    that differ between them (:func:`varying_params`; a scale axis by its factor), named
    under each group, so that every run has its own bar.

    Args:
        runs: The runs.
        keys: ``(metric key, label with unit)`` to chart; keys no run has are skipped.

    Returns:
        One figure (``compare_metrics``), or none when no run has any of the keys.
    """
    bars = _bar_groups(runs)
    labels = bars.labels
    charted = [(k, u) for k, u in keys if any(isinstance(r.metrics.get(k), (int, float)) for r in runs)]
    if not charted:
        return []
    cols = 2
    rows = (len(charted) + cols - 1) // cols
    group_w = max(4.5, 0.28 * len(bars.groups) * len(labels) + 1.5)
    fig, grid = plt.subplots(rows, cols, figsize=(2 * group_w, 2.9 * rows + 0.8), squeeze=False)
    axes = [a for row in grid for a in row]
    width = 0.8 / max(len(labels), 1)
    x = np.arange(len(bars.groups), dtype=np.float64)
    ticks = _group_ticks(bars)
    for ax, (key, unit) in zip(axes, charted, strict=False):
        for j, lab in enumerate(labels):
            ys = [
                bars.runs[(g, lab)].metrics.get(key) if (g, lab) in bars.runs else None for g in range(len(x))
            ]
            heights = [float(y) if isinstance(y, (int, float)) else np.nan for y in ys]
            ax.bar(
                x + (j - (len(labels) - 1) / 2) * width,
                heights,
                width * 0.95,
                color=fg.filter_color(lab),
                hatch=STRATEGY_HATCH.get(lab.rsplit("/", 1)[-1]),
                edgecolor="white",
                label=lab,
            )
        ax.set_xticks(x, ticks)
        ax.set_xlim(-0.5, len(x) - 0.5)
        if bars.point_keys:
            ax.set_xlabel(", ".join(bars.point_keys), fontsize="small")
        ax.set_ylabel(unit.rsplit("[", 1)[-1].rstrip("]").replace("-", "fraction") if "[" in unit else "")
        ax.set_title(unit, fontsize="medium")
        ax.grid(True, axis="y", alpha=0.3)
    for ax in axes[len(charted) :]:
        ax.set_visible(False)
    handles, names = axes[0].get_legend_handles_labels()
    fig.legend(handles, names, loc="upper center", ncol=min(len(labels), 6), fontsize="small", frameon=False)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 1.0 - 0.45 / (2.9 * rows + 0.8)))
    png = figure_png(fig, tight=False)
    shown = sorted(
        {lab.rsplit("/", 1)[-1] for lab in labels} & set(STRATEGY_HATCH), key=list(STRATEGY_HATCH).index
    )
    hatches = [f"{s} {_HATCH_NAMES.get(STRATEGY_HATCH[s], 'plain')}" for s in shown]
    by = f"log and {', '.join(bars.point_keys)} (named under each group)" if bars.point_keys else "log"
    cap = f"Metrics of every run, grouped by {by}; one colour per filter" + (
        f"; bars by delay strategy: {', '.join(hatches)}." if len(hatches) > 1 else "."
    )
    return [RenderedFigure("compare_metrics", cap, png)]


def log_name(run: RunFolder) -> str:
    """Short name of a run's log: the file or folder stem."""
    from pathlib import PurePath

    log = str(run.config.get("log") or run.marker.get("log") or "")
    return PurePath(log).stem or "log"
