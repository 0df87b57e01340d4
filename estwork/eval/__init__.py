"""Metrics of estimates against truth (DESIGN §8), computed after the replay from what it recorded.

Plain functions on arrays: :mod:`~estwork.eval.align` (alignments),
:mod:`~estwork.eval.trajectory` (RMSE, ATE, RPE), :mod:`~estwork.eval.consistency`
(NEES, NIS, whiteness); :func:`metrics` assembles a run's ``metrics.json``.
"""

from __future__ import annotations

from estwork.eval.align import Alignment, AlignmentTransform, align
from estwork.eval.consistency import (
    chi2_band,
    chi2_mean_band,
    innovation_whiteness,
    nees,
    nees_pv,
    nis,
    with_nees,
)
from estwork.eval.metrics import metrics, umeyama
from estwork.eval.trajectory import RpeUnit, ate, attitude_rmse, rpe, vector_rmse

__all__ = [
    "Alignment",
    "AlignmentTransform",
    "RpeUnit",
    "align",
    "ate",
    "attitude_rmse",
    "chi2_band",
    "chi2_mean_band",
    "innovation_whiteness",
    "metrics",
    "nees",
    "nees_pv",
    "nis",
    "rpe",
    "umeyama",
    "vector_rmse",
    "with_nees",
]
