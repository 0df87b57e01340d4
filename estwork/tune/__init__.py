"""Noise tunings fitted to the data by the innovation likelihood (``estwork tune``).

:mod:`~estwork.tune.params` names the tunable values and maps log-parameters onto a
tuning, :mod:`~estwork.tune.objective` replays logs and scores the likelihood (with a
cache and the resumable ``evaluations.csv``), :mod:`~estwork.tune.fit` runs the
bounded optimiser and the curvature, :mod:`~estwork.tune.output` writes the folder.
"""

from __future__ import annotations

from estwork.tune.fit import TuneResult, fit
from estwork.tune.objective import Objective, TuneLog
from estwork.tune.params import PARAMETERS, default_params, parse_params

__all__ = ["PARAMETERS", "Objective", "TuneLog", "TuneResult", "default_params", "fit", "parse_params"]
