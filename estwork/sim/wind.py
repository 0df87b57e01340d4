"""The contest's wind plugin: a mean force, a gust window, an air velocity for rotor drag."""

from __future__ import annotations

import numpy as np

from estwork.sim.params import WindParams
from estwork.typing import FloatArray

__all__ = ["Wind"]


def _unit(v: tuple[float, float, float], normalize: bool) -> FloatArray:
    a = np.asarray(v, dtype=np.float64)
    n = np.linalg.norm(a)
    return a / n if normalize and n > 0 else a


class Wind:
    """Wind force [N] and air velocity [m/s] in the world at time ``t_s``.

    The mean force acts at all times, the gust during ``[start, start + duration)``.
    With ``normalize_directions`` false the direction vectors scale the forces as the
    July-2014 plugin did (T3.2: 2 N along (1, 1, −0.3) gives 2.89 N).
    """

    def __init__(self, p: WindParams) -> None:
        self.p = p
        self._mean = p.force_n * _unit(p.direction, p.normalize_directions)
        self._gust = p.gust_force_n * _unit(p.gust_direction, p.normalize_directions)
        self._air = p.air_speed_mps * _unit(p.air_direction, True)

    def force_w(self, t_s: float) -> FloatArray:
        """Force on the body in the world frame [N], shape (3,)."""
        f = self._mean.copy()
        if (
            self.p.gust_duration_s > 0
            and self.p.gust_start_s <= t_s < self.p.gust_start_s + self.p.gust_duration_s
        ):
            f = f + self._gust
        return f

    def force_table_w(self, t_s: FloatArray) -> FloatArray:
        """:meth:`force_w` at each of ``t_s`` (shape (N,)), the same floats; shape (N, 3)."""
        t_s = np.asarray(t_s, dtype=np.float64)
        p = self.p
        f = np.tile(self._mean, (len(t_s), 1))
        if p.gust_duration_s > 0:
            gusty = (p.gust_start_s <= t_s) & (t_s < p.gust_start_s + p.gust_duration_s)
            f[gusty] = self._mean + self._gust
        return f

    def air_velocity_w(self, t_s: float) -> FloatArray:
        """Velocity of the air in the world [m/s], shape (3,)."""
        del t_s
        return self._air

    @property
    def disturbance_start_s(self) -> float | None:
        """When the first disturbance begins (None in still air)."""
        if self.p.force_n > 0:
            return 0.0
        if self.p.gust_force_n > 0 and self.p.gust_duration_s > 0:
            return self.p.gust_start_s
        return None
