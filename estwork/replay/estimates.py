"""What a replay produces: online states, innovations, compensated states, stats."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from estwork.errors import CovarianceError
from estwork.replay.stats import ReplayStats
from estwork.typing import FloatArray

__all__ = ["DivergenceError", "Estimates", "state_frame"]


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
        backend: The backend whose loop produced them (``filterpy``, ``fast``; what ``auto``
            picked), empty for estimates made otherwise (a closed-loop flight).
        filtered_pv_cov: ``pv_cov`` of each row of ``filtered``, shape (M, 6, 6); None when
            not recorded.
    """

    states: pd.DataFrame
    innovations: pd.DataFrame
    stats: ReplayStats = field(default_factory=ReplayStats)
    filter_name: str = ""
    strategy: str = ""
    filtered: pd.DataFrame | None = None
    pv_cov: FloatArray | None = None
    sensor_names: tuple[str, ...] = ()
    backend: str = ""
    filtered_pv_cov: FloatArray | None = None

    def __post_init__(self) -> None:
        stats: ReplayStats | Mapping[str, int | float] = self.stats
        if not isinstance(stats, ReplayStats):  # a metrics.json-style mapping
            object.__setattr__(self, "stats", ReplayStats.from_mapping(stats))


class DivergenceError(CovarianceError):
    """The filter diverged; ``estimates`` holds everything up to the step before."""

    def __init__(self, message: str, estimates: Estimates) -> None:
        super().__init__(message)
        self.estimates = estimates


def state_frame(
    t_ns: NDArray[np.int64],
    x: FloatArray,
    var: FloatArray,
    state_names: Sequence[str],
    cov_names: Sequence[str],
    done: NDArray[np.bool_] | None = None,
) -> pd.DataFrame:
    """The ``states`` frame of preallocated per-step arrays, without copying them.

    The frame's columns are views of ``x`` and ``var`` (pandas would otherwise copy a dict
    of columns into one block, doubling the largest output of a long replay for a moment);
    rows are selected, which copies, only when some step was not recorded.  Hand the arrays
    over: write no more into them.

    Args:
        t_ns: IMU stamps [ns], shape (N,).
        x: States, shape (N, n).
        var: Covariance diagonals, shape (N, m).
        state_names: Names of the n state columns.
        cov_names: Names of the m covariance entries (columns ``var_<name>``).
        done: Which steps were recorded, shape (N,); None or all true keeps every row.

    Returns:
        Index ``t_ns``; the state columns, then ``var_<name>``.
    """
    if done is not None and not bool(done.all()):
        t_ns, x, var = t_ns[done], x[done], var[done]
    cols = {n: x[:, j] for j, n in enumerate(state_names)}
    cols |= {f"var_{n}": var[:, j] for j, n in enumerate(cov_names)}
    return pd.DataFrame(cols, index=pd.Index(t_ns, name="t_ns", copy=False), copy=False)
