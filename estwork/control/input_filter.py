"""A low-pass on what the position loop reads: the estimate's position and velocity.

With the estimator in the loop the position and velocity estimates jump at every 10 Hz pose
update (by the Kalman gain times the innovation).  Through the backstepping gains those jumps
become steps of the desired tilt, which the stiff attitude loop follows within tens of
milliseconds: rate spikes that dominate the angular-velocity score.  Smoothing the position
loop's inputs with a critically damped second-order low-pass (two first-order sections at
``cutoff_hz``) spreads each step over ``~1/(2π f_c)`` seconds.  The position loop is linear in
its inputs, so this equals low-passing the tilt command; it adds lag, which the gain search
accounts for.  ``cutoff_hz = 0`` passes the inputs through.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from estwork.typing import FloatArray

__all__ = ["PositionInputFilter", "PositionInputParams"]


@dataclass(frozen=True, slots=True)
class PositionInputParams:
    """Settings of the position loop's input low-pass.

    Attributes:
        cutoff_hz: Cut-off of each of the two first-order sections [Hz]; 0 for none.
    """

    cutoff_hz: float = 0.0

    def __post_init__(self) -> None:
        if not (self.cutoff_hz >= 0 and math.isfinite(self.cutoff_hz)):
            msg = f"cutoff_hz must be >= 0, got {self.cutoff_hz}"
            raise ValueError(msg)


class PositionInputFilter:
    """Smoothed ``(p_wb, v_wb)`` for the position loop, one call per control period."""

    def __init__(self, params: PositionInputParams) -> None:
        self.p = params
        self._stages: list[FloatArray] | None = None

    def update(self, p_wb: FloatArray, v_wb: FloatArray, dt_s: float) -> tuple[FloatArray, FloatArray]:
        """Filter one sample.

        Args:
            p_wb: Position [m], shape (3,).
            v_wb: Velocity in the world [m/s], shape (3,).
            dt_s: Control period [s].

        Returns:
            The filtered position and velocity, shapes (3,) and (3,).
        """
        x = np.concatenate([p_wb, v_wb])
        if self.p.cutoff_hz == 0.0:
            return x[:3], x[3:]
        if self._stages is None:
            self._stages = [x.copy(), x.copy()]  # start settled on the first sample
        a = 1.0 - math.exp(-2.0 * math.pi * self.p.cutoff_hz * dt_s)
        s1, s2 = self._stages
        s1 = s1 + a * (x - s1)  # y ← y + a (x − y), twice
        s2 = s2 + a * (s1 - s2)
        self._stages = [s1, s2]
        return s2[:3].copy(), s2[3:].copy()
