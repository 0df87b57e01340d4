"""The innovation log-likelihood of a replay (prediction-error decomposition).

For a Kalman filter whose model and noise are right, the innovations ``ν_k`` are
independent Gaussians with covariance ``S_k``, so the likelihood of the
measurements factors into

    log L = −½ Σ_k ( dim_k · log 2π + log det S_k + ν_kᵀ S_k⁻¹ ν_k )

over the accepted updates (Schweppe 1965; Harvey 1989, §3.4; Shumway and Stoffer,
*Time Series Analysis*, §6.3).  Maximising it over the noise parameters is the
standard maximum-likelihood tuning of a Kalman filter, and needs no ground truth.
For a linearised filter (EKF, ESKF, UKF) it is the quasi-likelihood of the
linearisation.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

__all__ = ["innovation_loglik"]

_LOG_2PI = math.log(2.0 * math.pi)


def innovation_loglik(innovations: pd.DataFrame) -> float:
    """The log-likelihood of a replay's accepted innovations.

    Args:
        innovations: The replay's innovations frame, with columns ``dim`` (residual
            size k), ``logdet_S`` (log det of the innovation covariance S), ``nis``
            (νᵀ S⁻¹ ν) and ``accepted``; one row per update.

    Returns:
        ``−½ Σ (dim·log 2π + logdet_S + nis)`` over the accepted rows [nats]; 0 when none;
        ``-inf`` when a term is not finite.

    Raises:
        KeyError: A required column is missing.
    """
    ok = innovations["accepted"].to_numpy(dtype=bool)
    dim = innovations["dim"].to_numpy(dtype=np.float64)[ok]
    logdet = innovations["logdet_S"].to_numpy(dtype=np.float64)[ok]
    nis = innovations["nis"].to_numpy(dtype=np.float64)[ok]
    total = float(np.sum(dim * _LOG_2PI + logdet + nis))
    if not math.isfinite(total):
        return -math.inf
    return -0.5 * total
