"""Figures of a closed-loop flight, each drawn into an axis the caller owns.

Inputs are the frames of a flight folder (``estwork fly``, DESIGN §7): ``flight`` indexed by
``t_ns`` with the true state ``px py pz vx vy vz qx qy qz qw wx wy wz``, the reference
``ref_px ref_py ref_pz`` [m], rotor speeds ``w1 … w6`` [rad/s], the applied wind force
``fx fy fz`` [N] and the commands ``thrust_n roll_cmd pitch_cmd yaw_rate_cmd``.  The
disturbance windows are read from the applied force itself (where ``‖f‖ > 0``), so the
figures need nothing from the simulator.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import pandas as pd
from matplotlib.axes import Axes

from estwork.report.figures import PALETTE, TRUTH_COLOR
from estwork.typing import FloatArray

__all__ = [
    "COMMANDS",
    "disturbance_windows",
    "plot_angular_rate",
    "plot_command",
    "plot_position_vs_reference",
    "plot_rotor_speeds",
]

COMMANDS: tuple[tuple[str, str, str], ...] = (
    ("thrust_n", "thrust command", "N"),
    ("roll_cmd", "roll command", "rad"),
    ("pitch_cmd", "pitch command", "rad"),
    ("yaw_rate_cmd", "yaw-rate command", "rad/s"),
)
"""Command columns of ``flight.parquet``: (column, name, unit)."""

_DISTURBANCE_COLOR = "#E69F00"
_AXES = ("x", "y", "z")


def _time_s(flight: pd.DataFrame) -> FloatArray:
    t = flight.index.to_numpy(dtype=np.int64)
    return (t - (int(t[0]) if len(t) else 0)).astype(np.float64) * 1e-9


def disturbance_windows(flight: pd.DataFrame) -> list[tuple[float, float]]:
    """Intervals where a wind force acts, from the flight's ``fx fy fz`` columns.

    Args:
        flight: Flight frame with ``fx fy fz`` [N], index ``t_ns``.

    Returns:
        ``(start_s, end_s)`` relative to the first sample [s], in time order; empty in still
        air or without force columns.  A window still open at the end ends at the last sample.
    """
    if not {"fx", "fy", "fz"} <= set(flight.columns) or not len(flight):
        return []
    on = np.linalg.norm(flight[["fx", "fy", "fz"]].to_numpy(dtype=np.float64), axis=1) > 0.0
    t_s = _time_s(flight)
    edges = np.flatnonzero(np.diff(np.r_[False, on, False].astype(np.int8)))
    starts, ends = edges[0::2], edges[1::2] - 1
    return [(float(t_s[a]), float(t_s[b])) for a, b in zip(starts, ends, strict=True)]


def _mark_disturbances(ax: Axes, windows: list[tuple[float, float]]) -> None:
    for i, (a, b) in enumerate(windows):
        ax.axvspan(a, b, color=_DISTURBANCE_COLOR, alpha=0.15, lw=0, label="wind" if i == 0 else "_nolegend_")


def plot_position_vs_reference(
    ax: Axes,
    flight: pd.DataFrame,
    *,
    axis: Literal["x", "y", "z"] = "x",
    estimates: pd.DataFrame | None = None,
    label: str = "estimate",
    color: str | None = None,
) -> None:
    """True position of one world axis against the reference, the wind window shaded.

    Args:
        ax: Axis to draw into.
        flight: Flight frame (``p<axis>``, ``ref_p<axis>`` [m], ``fx fy fz`` [N]).
        axis: ``x``, ``y`` or ``z``.
        estimates: Online estimates the position loop flew on (``p<axis>`` [m], index ``t_ns``
            on the flight's clock), drawn too; None on truth.
        label: Legend label of the estimate.
        color: Colour of the estimate (default the first palette colour).
    """
    if axis not in _AXES:
        msg = f"axis must be one of {_AXES}; got {axis!r}"
        raise ValueError(msg)
    t_s = _time_s(flight)
    _mark_disturbances(ax, disturbance_windows(flight))
    ax.plot(t_s, flight[f"ref_p{axis}"].to_numpy(), color="0.5", ls="--", lw=1.0, label="reference")
    ax.plot(t_s, flight[f"p{axis}"].to_numpy(), color=TRUTH_COLOR, lw=0.9, label="true position")
    if estimates is not None and len(estimates):
        t_e = (estimates.index.to_numpy(dtype=np.int64) - int(flight.index[0])) * 1e-9
        ax.plot(
            t_e, estimates[f"p{axis}"].to_numpy(), color=color or PALETTE[0], lw=0.7, alpha=0.8, label=label
        )
    ax.set_xlabel("time [s]")
    ax.set_ylabel(f"p{axis} [m]")
    ax.set_title(f"Position {axis} against the reference (wind shaded)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize="small")


def plot_angular_rate(ax: Axes, flight: pd.DataFrame) -> None:
    """True body rates ``ω_wb_b`` per axis and their norm, the wind window shaded.

    Args:
        ax: Axis to draw into.
        flight: Flight frame (``wx wy wz`` [rad/s], ``fx fy fz`` [N]).
    """
    t_s = _time_s(flight)
    _mark_disturbances(ax, disturbance_windows(flight))
    w = flight[["wx", "wy", "wz"]].to_numpy(dtype=np.float64)
    for i, a in enumerate(_AXES):
        ax.plot(t_s, w[:, i], color=PALETTE[i], lw=0.7, label=f"ω{a}")
    ax.plot(t_s, np.linalg.norm(w, axis=1), color=TRUTH_COLOR, lw=0.8, label="‖ω‖")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("body rate [rad/s]")
    ax.set_title("Angular rate ω_wb_b (true)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize="small", ncol=4)


def plot_rotor_speeds(ax: Axes, flight: pd.DataFrame) -> None:
    """Speed of every rotor ``w1 … wN``, the wind window shaded.

    Args:
        ax: Axis to draw into.
        flight: Flight frame (``w1 …`` [rad/s], ``fx fy fz`` [N]).
    """
    t_s = _time_s(flight)
    _mark_disturbances(ax, disturbance_windows(flight))
    rotors = [c for c in flight.columns if c.startswith("w") and c[1:].isdigit()]
    for j, c in enumerate(sorted(rotors, key=lambda c: int(c[1:]))):
        ax.plot(t_s, flight[c].to_numpy(), color=PALETTE[j % len(PALETTE)], lw=0.7, label=f"rotor {c[1:]}")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("rotor speed [rad/s]")
    ax.set_title("Rotor speeds")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize="small", ncol=3)


def plot_command(ax: Axes, flight: pd.DataFrame, *, column: str) -> None:
    """One command of the position loop over time, the wind window shaded.

    Args:
        ax: Axis to draw into.
        flight: Flight frame with the command columns of :data:`COMMANDS`.
        column: One of the :data:`COMMANDS` columns.
    """
    known = {c: (n, u) for c, n, u in COMMANDS}
    if column not in known:
        msg = f"column must be one of {sorted(known)}; got {column!r}"
        raise ValueError(msg)
    name, unit = known[column]
    t_s = _time_s(flight)
    _mark_disturbances(ax, disturbance_windows(flight))
    ax.plot(t_s, flight[column].to_numpy(), color=PALETTE[3], lw=0.8, label=name)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(f"{name} [{unit}]")
    ax.set_title(name.capitalize())
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize="small")
