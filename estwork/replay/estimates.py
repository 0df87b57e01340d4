"""What a replay produces: online states, innovations, compensated states, stats."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import pandas as pd

from estwork.errors import CovarianceError
from estwork.replay.stats import ReplayStats
from estwork.typing import FloatArray

__all__ = ["DivergenceError", "Estimates"]


@dataclass(frozen=True, slots=True)
class Estimates:
    """What a replay produced.

    Attributes:
        states: Index IMU ``t_ns``; the filter's state columns and ``var_<name>`` of its
            covariance diagonal.  These are online estimates: what a controller had then.
            (``estwork.eval.with_nees`` adds ``nees_pv`` against truth.)
        innovations: Index measurement ``t_ns``; ``t_recv_ns``, ``lag_ns``, ``dim``,
            ``nu_0 … nu_5``, ``var_nu_0 … var_nu_5`` (diagonal of S), ``logdet_S``, ``nis``,
            ``accepted`` (as decided when the measurement arrived), ``sensor`` (index into
            ``sensor_names``).
        stats: Counts and timing.
        filter_name: Filter that ran.
        strategy: Delay strategy that ran.
        filtered: From a strategy that produces them (``reprocess``), the delay-compensated
            states: each IMU stamp with every measurement stamped up to it applied (what
            processing in stamp order gives); same columns as ``states``.  None otherwise.
        pv_cov: Covariance of the position and velocity blocks of each row of ``states``
            [m², m²/s, m²/s²], shape (N, 6, 6); None when not recorded (no truth to score
            against, or a filter without those blocks).
        sensor_names: Topic of each pose sensor (``innovations.sensor`` indexes it); empty
            for a replay of one sensor modelled by the tuning.
    """

    states: pd.DataFrame
    innovations: pd.DataFrame
    stats: ReplayStats = field(default_factory=ReplayStats)
    filter_name: str = ""
    strategy: str = ""
    filtered: pd.DataFrame | None = None
    pv_cov: FloatArray | None = None
    sensor_names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        stats: ReplayStats | Mapping[str, int | float] = self.stats
        if not isinstance(stats, ReplayStats):  # a metrics.json-style mapping
            object.__setattr__(self, "stats", ReplayStats.from_mapping(stats))


class DivergenceError(CovarianceError):
    """The filter diverged; ``estimates`` holds everything up to the step before."""

    def __init__(self, message: str, estimates: Estimates) -> None:
        super().__init__(message)
        self.estimates = estimates
