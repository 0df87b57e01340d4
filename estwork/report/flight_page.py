"""``write_flight_report``: the report of one flight folder, ``report.html`` and ``figures/*.png``.

The page holds the contest scores beside the seed team's, the command line, the flight's
figures (:mod:`estwork.report.flight`: position against reference per axis with the wind
marked, angular rate, rotor speeds, commands) and, for a flight on the estimate, the
estimation figures of :mod:`estwork.report.panels` (estimate against truth with ±3σ, NEES,
NIS).  The HTML embeds its figures; the PNGs sit beside it in ``figures/``.
"""

from __future__ import annotations

import html
import json
import math
from pathlib import Path
from typing import Any, Literal

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import pandas as pd

from estwork.config import read_toml
from estwork.errors import DataError
from estwork.replay.rundir import RunFolder
from estwork.report import flight as ff
from estwork.report.build import PAGE_CSS, figure_html
from estwork.report.flight_text import limits_text, never_settled_text
from estwork.report.panels import RenderedFigure, figure_png, run_figures

__all__ = ["ESTIMATION_FIGURES", "FLIGHT_FIGURES", "SCORES", "flight_figures", "write_flight_report"]

SCORES: tuple[tuple[str, str, str], ...] = (
    ("settling_time_s", "settling time", "s"),
    ("position_rms_m", "position RMS", "m"),
    ("angular_velocity_rms_radps", "angular-velocity RMS", "rad/s"),
)
"""The contest scores of ``metrics.json`` (DESIGN §7): (key, name, unit)."""

FLIGHT_FIGURES = ("position_reference", "angular_rate", "rotor_speeds", "commands")
"""Figures drawn from ``flight.parquet``, in page order."""

ESTIMATION_FIGURES = frozenset({"position_error", "velocity_error", "nees", "nis"})
"""Figures of :mod:`estwork.report.panels` a flight on the estimate adds."""


def _png(fig: Any) -> bytes:
    return figure_png(fig)


def _axes(n: int, height_in: float = 2.2) -> tuple[Any, list[Any]]:
    fig, grid = plt.subplots(n, 1, figsize=(9.0, height_in * n + 0.4), squeeze=False)
    return fig, [a for row in grid for a in row]


def flight_figures(flight: pd.DataFrame, estimates: pd.DataFrame | None, label: str) -> list[RenderedFigure]:
    """The figures of :data:`FLIGHT_FIGURES`.

    Args:
        flight: ``flight.parquet``.
        estimates: Online estimates the position loop flew on, or None on truth.
        label: Name of the estimator (``ekf/reprocess``) or ``truth``.

    Returns:
        One figure per name of :data:`FLIGHT_FIGURES`.
    """
    out = []
    fig, axes = _axes(3)
    axes_xyz: tuple[Literal["x", "y", "z"], ...] = ("x", "y", "z")
    for ax, axis in zip(axes, axes_xyz, strict=True):
        ff.plot_position_vs_reference(ax, flight, axis=axis, estimates=estimates, label=f"{label} online")
    cap = (
        f"{label}: true position per world axis against the reference [m]"
        + (", with the online estimate the position loop flew on" if estimates is not None else "")
        + "; wind window shaded."
    )
    out.append(RenderedFigure("position_reference", cap, _png(fig)))
    fig, axes = _axes(1, 3.0)
    ff.plot_angular_rate(axes[0], flight)
    out.append(RenderedFigure("angular_rate", f"{label}: true body rates and their norm [rad/s].", _png(fig)))
    fig, axes = _axes(1, 3.0)
    ff.plot_rotor_speeds(axes[0], flight)
    out.append(RenderedFigure("rotor_speeds", f"{label}: rotor speeds [rad/s].", _png(fig)))
    fig, axes = _axes(len(ff.COMMANDS), 1.9)
    for ax, (col, _, _) in zip(axes, ff.COMMANDS, strict=True):
        ff.plot_command(ax, flight, column=col)
    cap = f"{label}: commands of the position loop (thrust, roll, pitch, yaw rate)."
    out.append(RenderedFigure("commands", cap, _png(fig)))
    return out


def _read(folder: Path) -> tuple[pd.DataFrame, dict[str, Any], dict[str, Any], RunFolder | None]:
    """flight, metrics, config and the estimator's run (None on truth)."""
    shown = repr(str(folder))
    try:
        flight = pd.read_parquet(folder / "flight.parquet")
        metrics: dict[str, Any] = json.loads((folder / "metrics.json").read_text(encoding="utf-8"))
        config = read_toml(folder / "config.toml")
        if not (folder / "estimates.parquet").is_file():
            return flight, metrics, config, None
        filtered, truth_at = folder / "estimates_filtered.parquet", folder / "truth_at_estimates.parquet"
        run = RunFolder(
            path=folder,
            config=config,
            metrics={
                **metrics.get("estimation", {}),
                "filter": config.get("filter"),
                "oosm": config.get("oosm"),
            },
            states=pd.read_parquet(folder / "estimates.parquet"),
            innovations=pd.read_parquet(folder / "innovations.parquet"),
            filtered=pd.read_parquet(filtered) if filtered.is_file() else None,
            truth_at=pd.read_parquet(truth_at) if truth_at.is_file() else None,
            marker={},
        )
    except (OSError, ValueError) as err:
        msg = f"flight folder {shown} has a missing or unreadable file: {err}"
        raise DataError(msg) from err
    return flight, metrics, config, run


def _fmt(value: Any, unit: str) -> str:
    if not isinstance(value, int | float) or not math.isfinite(float(value)):
        return "—"
    return f"{value:.2f} {unit}" if unit == "s" else f"{value:.4f} {unit}"


def _value(metrics: dict[str, Any], key: str, unit: str) -> str:
    """A score as shown: ``never (…)`` for a settling time never reached, ``—`` for none."""
    if key == "settling_time_s" and metrics.get("settled") is False:
        return never_settled_text(metrics.get("final_position_error_m"))
    return _fmt(metrics.get(key), unit)


def _below_seed(metrics: dict[str, Any], key: str, seed_value: Any) -> str:
    """``yes``/``no`` against the seed team's figure; ``not compared`` when the flight is not the task."""
    if not isinstance(seed_value, int | float):
        return "—"
    if metrics.get("seed_scores_note"):
        return "not compared"
    if key == "settling_time_s" and metrics.get("settled") is False:
        return "no"
    v = metrics.get(key)
    if isinstance(v, int | float) and math.isfinite(float(v)):
        return "yes" if v < seed_value else "no"
    return "—"


def _score_table(metrics: dict[str, Any]) -> str:
    seed = metrics.get("seed_scores") or {}
    rows = []
    for key, name, unit in SCORES:
        s = seed.get(key)
        rows.append(
            f"<tr><td>{html.escape(name)} ({key})</td><td>{html.escape(_value(metrics, key, unit))}</td>"
            f"<td>{_fmt(s, unit)}</td><td>{_below_seed(metrics, key, s)}</td></tr>"
        )
    head = "<thead><tr><th>score</th><th>this flight</th><th>seed team</th><th>below seed</th></tr></thead>"
    return f"<table id=scores>{head}<tbody>{''.join(rows)}</tbody></table>"


def write_flight_report(folder: Path) -> Path:
    """Write ``report.html`` and ``figures/*.png`` into a flight folder.

    Args:
        folder: A flight folder holding ``flight.parquet``, ``metrics.json``, ``config.toml``
            and, for a flight on the estimate, ``estimates.parquet`` and ``innovations.parquet``
            (the folder is typically still being written by ``estwork fly``).

    Returns:
        The path of ``report.html``.

    Raises:
        DataError: A file is missing or unreadable (named in the message).
    """
    flight, metrics, config, run = _read(folder)
    label = "truth" if run is None else run.label
    figures = flight_figures(flight, None if run is None else run.states, label)
    if run is not None:
        figures += run_figures(run, only=ESTIMATION_FIGURES)
    title = f"Flight {config.get('scenario', '')} on {label}"
    parts = [f"<h1>{html.escape(title)}</h1>"]
    if metrics.get("diverged"):
        parts.append(
            f"<p><b>Diverged {html.escape(str(metrics['diverged']))}</b>; what was flown is shown.</p>"
        )
    parts += [
        f"<p>Command: <code>{html.escape(str(config.get('command', '(not recorded)')))}</code>; "
        f"gains <code>{html.escape(str(config.get('gains_file', '')))}</code>, "
        f"seed {html.escape(str(config.get('seed', '')))}.</p>",
        "<h2>Scores</h2>",
        "<p class=note>Over the window from 10 s to the end (DESIGN §7): RMS of ‖p − p_ref‖ and of ‖ω‖ "
        "on the true state; settling = time from the wind onset until ‖p − p_ref‖ stays inside 0.05 m.</p>",
        _score_table(metrics),
    ]
    if metrics.get("seed_scores_note"):
        parts.append(
            f"<p class=note id=seed-note><b>{html.escape(str(metrics['seed_scores_note']))}</b>.</p>"
        )
    limits = limits_text(metrics)
    if limits:
        parts.append(f"<p class=note id=limits>Saturation: {html.escape(limits)}.</p>")
    est = metrics.get("estimation")
    if isinstance(est, dict):
        keys = ("position_rmse_m", "velocity_rmse_mps", "nees_in_band_fraction", "nis_in_band_fraction")
        cells = "".join(f"<tr><td>{k}</td><td>{_fmt(est.get(k), '')}</td></tr>" for k in keys if k in est)
        parts += ["<h2>Estimation</h2>", f"<table><tbody>{cells}</tbody></table>"]
    parts.append("<h2>Figures</h2>")
    pngs: dict[str, bytes] = {}
    for fig in figures:
        name = f"flight_{fig.name}.png"
        pngs[name] = fig.png
        parts.append(figure_html(fig, name))
    page = (
        "<!DOCTYPE html><html lang=en><head><meta charset=utf-8>"
        f"<title>{html.escape(title)}</title><style>{PAGE_CSS}</style></head><body>"
        + "\n".join(parts)
        + "</body></html>\n"
    )
    (folder / "figures").mkdir(exist_ok=True)
    for name, data in sorted(pngs.items()):
        (folder / "figures" / name).write_bytes(data)
    (folder / "report.html").write_text(page, encoding="utf-8")
    return folder / "report.html"
