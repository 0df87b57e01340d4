"""The compensated estimates' NEES: the full 6×6 p/v block, as the online NEES beside it."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pytest
from scipy.stats import chi2

from estwork.eval import metrics, with_nees
from estwork.filters.base import Estimate, Innovation, Measurement
from estwork.filters.layout import POSITION, VELOCITY
from estwork.filters.registry import default_tuning, make_filter
from estwork.io import Log
from estwork.replay import replay
from estwork.typing import FloatArray


class _KeepCompensated:
    """Every compensated state as handed out, with its whole covariance."""

    def __init__(self) -> None:
        self.kept: list[Estimate] = []

    def on_online(self, k: int, t_ns: int, x: FloatArray, P: FloatArray) -> None:
        del k, t_ns, x, P

    def on_innovation(self, z: Measurement, innovation: Innovation) -> None:
        del z, innovation

    def on_compensated(self, estimate: Estimate) -> None:
        self.kept.append(estimate)

    def on_compensated_block(self, estimates: Sequence[Estimate]) -> None:
        self.kept.extend(estimates)


def _by_hand(kept: list[Estimate], log: Log, filter_name: str) -> FloatArray:
    """``eᵀ P_pv⁻¹ e`` of the first state per stamp, truth interpolated linearly, P from the filter."""
    filt = make_filter(filter_name, default_tuning(filter_name))
    p, v = filt.blocks[POSITION], filt.blocks[VELOCITY]
    rows = np.r_[filt.cov_blocks[POSITION], filt.cov_blocks[VELOCITY]]
    first: dict[int, Estimate] = {}
    for e in kept:
        first.setdefault(e.t_ns, e)
    assert log.truth is not None
    truth = log.truth
    t_truth = truth.index.to_numpy().astype(np.float64)
    values = []
    for t_ns in sorted(first):
        e = first[t_ns]
        if not t_truth[0] <= t_ns <= t_truth[-1]:
            continue
        want = [
            np.interp(float(t_ns), t_truth, truth[c].to_numpy()) for c in ("px", "py", "pz", "vx", "vy", "vz")
        ]
        err = np.r_[e.x[p], e.x[v]] - np.array(want)
        P = e.P[np.ix_(rows, rows)]
        values.append(float(err @ np.linalg.inv(P) @ err))
    return np.array(values)


@pytest.mark.parametrize("filter_name", ["ekf", "eskf"])
def test_compensated_nees_uses_the_full_position_velocity_block(flight: Log, filter_name: str) -> None:
    tuning = default_tuning(filter_name)
    if flight.meta.p_bs is not None:
        tuning = tuning.with_lever_arm(flight.meta.p_bs)
    keep = _KeepCompensated()
    est = replay(flight, filter_name, "reprocess", tuning, init="truth", recorders=(keep,))
    values = _by_hand(keep.kept, flight, filter_name)
    lo, hi = chi2.ppf([0.025, 0.975], 6)
    m = metrics(with_nees(est, flight.truth), flight.truth)
    assert m["nees_mean_filtered"] == pytest.approx(values.mean(), rel=1e-6)
    assert m["nees_in_band_fraction_filtered"] == pytest.approx(
        np.mean((values >= lo) & (values <= hi)), abs=1e-9
    )
    assert est.filtered is not None
    scored = with_nees(est, flight.truth).filtered
    assert scored is not None and np.nanmean(scored["nees_pv"].to_numpy()) == pytest.approx(
        values.mean(), rel=1e-6
    )
    # the compiled loop records the same blocks
    fast = replay(flight, filter_name, "reprocess", tuning, init="truth", backend="fast")
    assert fast.backend == "fast"
    m_fast = metrics(fast, flight.truth)
    for key in ("nees_mean_filtered", "nees_in_band_fraction_filtered"):
        assert m_fast[key] == pytest.approx(m[key], rel=1e-9, abs=1e-12)
