"""The innovation log-likelihood of a replay (no truth needed).

For a Kalman filter the innovations ν_k are, under the model, independent Gaussians
N(0, S_k); the log-likelihood of the measurements given the model parameters
(tuning, clock offset …) is the sum of their log densities (the prediction-error
decomposition):

    log L = −½ Σ_k (dim_k · log 2π + log det S_k + ν_kᵀ S_k⁻¹ ν_k)

Only accepted (applied) updates count: a gated measurement did not enter the filter.
Shared by ``estwork calibrate`` (clock offset) and ``estwork tune`` (noise parameters).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

__all__ = ["innovation_loglik"]

_COLUMNS = ("dim", "logdet_S", "nis", "accepted")


def innovation_loglik(innovations: pd.DataFrame) -> float:
    """Gaussian log-likelihood of the accepted innovations.

    Args:
        innovations: The ``innovations`` frame of a replay, with columns ``dim``
            (residual size), ``logdet_S`` (log det of the innovation covariance),
            ``nis`` (νᵀS⁻¹ν) and ``accepted``; one row per update.

    Returns:
        ``−½ Σ (dim·log 2π + logdet_S + nis)`` over the accepted rows [nats];
        0.0 when no row is accepted.

    Raises:
        KeyError: A required column is missing.
    """
    missing = [c for c in _COLUMNS if c not in innovations.columns]
    if missing:
        msg = f"innovations lack the columns {missing} (needed for the log-likelihood)"
        raise KeyError(msg)
    rows = innovations["accepted"].to_numpy(dtype=bool)
    dim = innovations["dim"].to_numpy(dtype=np.float64)[rows]
    logdet = innovations["logdet_S"].to_numpy(dtype=np.float64)[rows]
    nis = innovations["nis"].to_numpy(dtype=np.float64)[rows]
    return float(-0.5 * np.sum(dim * math.log(2.0 * math.pi) + logdet + nis))
