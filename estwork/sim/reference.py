"""Reference trajectories: hover, figure-eight, step climb."""

from __future__ import annotations

import numpy as np

from estwork.control.base import Reference
from estwork.sim.params import ReferenceParams
from estwork.typing import FloatArray

__all__ = ["reference_at", "reference_table"]


def _smoothstep(x: float) -> float:
    x = min(max(x, 0.0), 1.0)
    return x * x * x * (10 - 15 * x + 6 * x * x)


def _position(p: ReferenceParams, t_s: float) -> FloatArray:
    c = np.asarray(p.position_m, dtype=np.float64)
    tau = t_s - p.start_s
    if p.kind == "hover" or tau <= 0:
        return c
    if p.kind == "figure8":
        w = 2 * np.pi / p.period_s
        amp = p.amplitude_m * _smoothstep(tau / p.period_s)  # grow into the pattern over one period
        return np.asarray(c + np.array([amp * np.sin(w * tau), 0.5 * amp * np.sin(2 * w * tau), 0.0]))
    steps = np.floor(tau / p.period_s)
    frac = _smoothstep((tau - steps * p.period_s) / min(1.0, p.period_s))  # each climb takes 1 s
    return np.asarray(c + np.array([0.0, 0.0, p.step_m * (steps + frac)]))


def reference_at(p: ReferenceParams, t_s: float) -> Reference:
    """The reference at ``t_s``; velocity and acceleration by central differences (h = 1 ms)."""
    h = 1e-3
    x0, xm, xp = _position(p, t_s), _position(p, t_s - h), _position(p, t_s + h)
    return Reference(x0, (xp - xm) / (2 * h), (xp - 2 * x0 + xm) / (h * h), p.yaw_rad)


def _positions(p: ReferenceParams, t_s: FloatArray) -> FloatArray:
    """:func:`_position` at each of ``t_s`` (shape (N,)), the same floats; shape (N, 3)."""
    c = np.asarray(p.position_m, dtype=np.float64)
    out = np.tile(c, (len(t_s), 1))
    tau = t_s - p.start_s
    moving = tau > 0
    if p.kind == "hover" or not moving.any():
        return out
    tau = tau[moving]
    if p.kind == "figure8":
        w = 2 * np.pi / p.period_s
        amp = p.amplitude_m * _smoothsteps(tau / p.period_s)
        out[moving, 0] = c[0] + amp * np.sin(w * tau)
        out[moving, 1] = c[1] + 0.5 * amp * np.sin(2 * w * tau)
        out[moving, 2] = c[2] + 0.0
        return out
    steps = np.floor(tau / p.period_s)
    frac = _smoothsteps((tau - steps * p.period_s) / min(1.0, p.period_s))
    out[moving, 0] = c[0] + 0.0
    out[moving, 1] = c[1] + 0.0
    out[moving, 2] = c[2] + p.step_m * (steps + frac)
    return out


def _smoothsteps(x: FloatArray) -> FloatArray:
    """:func:`_smoothstep` of each entry (Python's ``min(max(x, 0), 1)``, signed zeros too)."""
    x = np.where(x < 0.0, 0.0, x)
    x = np.where(x > 1.0, 1.0, x)
    return np.asarray(x * x * x * (10 - 15 * x + 6 * x * x), dtype=np.float64)


def reference_table(p: ReferenceParams, t_s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Positions, velocities and accelerations of :func:`reference_at` at all of ``t_s``, bit for bit.

    Args:
        p: Reference parameters.
        t_s: Times [s], shape (N,).

    Returns:
        ``p_w`` [m], ``v_w`` [m/s] and ``a_w`` [m/s²], each of shape (N, 3).
    """
    h = 1e-3
    t_s = np.asarray(t_s, dtype=np.float64)
    x0, xm, xp = _positions(p, t_s), _positions(p, t_s - h), _positions(p, t_s + h)
    return x0, (xp - xm) / (2 * h), (xp - 2 * x0 + xm) / (h * h)
