"""Type aliases shared by the package."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["BoolArray", "FloatArray", "FloatColumns", "IntArray", "TimeNs"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]
FloatColumns = tuple[FloatArray, ...]
"""The components of a per-sample vector as separate (N,) arrays (e.g. ``wx, wy, wz``)."""
TimeNs = int
