"""NEES of recorded states against truth, computed after the run (the replay loop never sees truth)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd

from estwork.io.truth import associate_truth
from estwork.replay.estimates import Estimates
from estwork.typing import FloatArray

__all__ = ["NEES_COLUMN", "nees_pv", "with_nees"]

NEES_COLUMN = "nees_pv"
"""Column of ``states`` that :func:`with_nees` adds."""

_PV_COLUMNS = ["px", "py", "pz", "vx", "vy", "vz"]


def nees_pv(est: Estimates, truth: pd.DataFrame | None) -> FloatArray:
    """Position+velocity NEES ``eᵀ P⁻¹ e`` of every online state (6 dof).

    Args:
        est: Estimates with ``pv_cov`` recorded.
        truth: Truth frame, or None.

    Returns:
        One value per row of ``est.states``, shape (N,): NaN without truth at the stamp
        (or without a recorded covariance), inf where the block is singular.
    """
    s = est.states
    out = np.full(len(s), np.nan)
    cov = est.pv_cov
    if truth is None or not len(truth) or cov is None or not set(_PV_COLUMNS) <= set(s.columns) or not len(s):
        return out
    tr = associate_truth(truth, s.index.to_numpy())
    rows = np.flatnonzero(tr.mask)
    e = s[_PV_COLUMNS].to_numpy()[rows] - np.hstack([tr.p_wb, tr.v_wb])
    for r, k in enumerate(rows):
        try:
            out[k] = float(e[r] @ np.linalg.solve(cov[k], e[r]))
        except np.linalg.LinAlgError:
            out[k] = np.inf
    return out


def with_nees(est: Estimates, truth: pd.DataFrame | None) -> Estimates:
    """The estimates with a ``nees_pv`` column appended to ``states`` (NaN without truth)."""
    states = est.states.copy()
    states[NEES_COLUMN] = nees_pv(est, truth)
    return replace(est, states=states)
