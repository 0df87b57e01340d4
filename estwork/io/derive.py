"""Quantities derived from a stream when its format does not carry them."""

from __future__ import annotations

import numpy as np

from estwork.typing import FloatArray, IntArray

__all__ = ["differentiate"]


def differentiate(t_ns: IntArray, p: FloatArray) -> FloatArray:
    """Velocity by central differences of positions over their stamps (``np.gradient``).

    Args:
        t_ns: Stamps [ns], strictly increasing, shape (N,).
        p: Positions [m], shape (N, 3).

    Returns:
        Velocities [m/s], shape (N, 3); zeros when N < 2.
    """
    if len(t_ns) < 2:
        return np.zeros_like(p)
    t_s = (t_ns - t_ns[0]) * 1e-9
    return np.asarray(np.gradient(p, t_s, axis=0), dtype=np.float64)
