"""The innovation log-likelihood of a replay against an independent computation from ν and S."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from estwork.eval.likelihood import innovation_loglik
from estwork.filters import make_filter
from estwork.filters.base import Estimate, Innovation, Measurement
from estwork.filters.tuning import MeasurementTuning, Tuning
from estwork.io import Log
from estwork.replay import replay
from estwork.typing import FloatArray


class _KeepS:
    """Keeps every innovation with its full S."""

    def __init__(self) -> None:
        self.items: list[Innovation] = []

    def on_online(self, k: int, t_ns: int, x: FloatArray, P: FloatArray) -> None:
        del k, t_ns, x, P

    def on_innovation(self, z: Measurement, innovation: Innovation) -> None:
        del z
        self.items.append(innovation)

    def on_compensated(self, estimate: Estimate) -> None:
        del estimate


def test_replay_likelihood_equals_the_sum_over_innovations_and_their_covariances(flight: Log) -> None:
    tuning = Tuning(
        measurement=MeasurementTuning(position_std_m=0.01, use_message_covariance=False),
        lever_arm_m=(0.03, -0.07, 0.1),
    )
    keep = _KeepS()
    est = replay(flight, make_filter("eskf", tuning), "reprocess", tuning, init="truth", recorders=[keep])
    assert len(keep.items) == len(est.innovations) > 50
    expected = 0.0
    for inn in keep.items:
        if not inn.accepted:
            continue
        sign, logdet = np.linalg.slogdet(2.0 * math.pi * inn.S)
        assert sign > 0
        expected -= 0.5 * (logdet + float(inn.nu @ np.linalg.solve(inn.S, inn.nu)))
    assert innovation_loglik(est.innovations) == pytest.approx(expected, rel=1e-10, abs=1e-8)
    assert np.allclose(est.innovations["logdet_S"], [np.linalg.slogdet(i.S)[1] for i in keep.items])


def test_likelihood_counts_only_accepted_rows_and_is_minus_inf_when_a_term_is_not_finite() -> None:
    frame = pd.DataFrame(
        {"dim": [3, 3], "logdet_S": [-20.0, 5.0], "nis": [2.5, 1e9], "accepted": [True, False]}
    )
    assert innovation_loglik(frame) == -0.5 * (3 * math.log(2 * math.pi) - 20.0 + 2.5)
    frame.loc[0, "nis"] = math.inf
    assert innovation_loglik(frame) == -math.inf
    assert innovation_loglik(frame.iloc[:0]) == 0.0
