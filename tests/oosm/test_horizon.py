"""``horizon``: its delayed filter is the stamp-ordered filter; its output predictor tracks it."""

from __future__ import annotations

import numpy as np
import pytest

from estwork.errors import OosmError
from estwork.eval import metrics
from estwork.filters import Tuning, make_filter
from estwork.io import Log
from estwork.oosm import Gate, HorizonOptions, make_strategy
from estwork.replay import replay
from estwork.sim.kinematic import SyntheticSpec, synthetic_log

TUNING = Tuning(lever_arm_m=(0.03, -0.07, 0.1))
LOG = synthetic_log(SyntheticSpec(duration_s=4.0, pose_rate_hz=20.0), seed=5)  # lag 0.1 s


def _jittered(log: Log, seed: int) -> Log:
    """Random extra latency per message (0 … 60 ms), so messages overtake each other."""
    rng = np.random.default_rng(seed)
    pose = log.pose.copy()
    pose["t_recv_ns"] = pose["t_recv_ns"].to_numpy() + rng.integers(0, 60_000_000, len(pose))
    return Log(log.imu, pose, log.truth, log.meta)


@pytest.mark.parametrize("filter_name", ["ekf", "eskf"])
def test_delayed_filter_equals_reprocess_at_the_horizon(filter_name: str) -> None:
    ref = replay(LOG, make_filter(filter_name, TUNING), "reprocess", TUNING, init="truth")
    opts = HorizonOptions(delay_s=0.15)
    est = replay(
        LOG, make_filter(filter_name, TUNING), "horizon", TUNING, init="truth", strategy_options=opts
    )
    assert est.filtered is not None and ref.filtered is not None
    common = est.filtered.index.intersection(ref.filtered.index)
    assert len(common) > 0.9 * len(LOG.imu) - 0.15 * 200
    np.testing.assert_allclose(
        est.filtered.loc[common].to_numpy(), ref.filtered.loc[common].to_numpy(), rtol=0, atol=1e-9
    )


@pytest.mark.parametrize("filter_name", ["ekf", "eskf"])
def test_output_predictor_tracks_the_truth_with_jitter(filter_name: str) -> None:
    log = _jittered(LOG, 7)
    ref = metrics(replay(log, make_filter(filter_name, TUNING), "reprocess", TUNING, init="truth"), log.truth)
    est = replay(log, make_filter(filter_name, TUNING), "horizon", TUNING, init="truth")
    m = metrics(est, log.truth)
    assert np.isfinite(est.states.to_numpy()).all()
    assert m["position_rmse_m"] < 1.5 * ref["position_rmse_m"] + 0.005


def test_the_output_predictor_is_corrected_toward_the_filter() -> None:
    # with a huge time constant the predictor is barely corrected: it drifts more than with PX4's 0.25 s
    tight = replay(
        LOG,
        make_filter("eskf", TUNING),
        "horizon",
        TUNING,
        init="truth",
        strategy_options=HorizonOptions(delay_s=0.15),
    )
    loose = replay(
        LOG,
        make_filter("eskf", TUNING),
        "horizon",
        TUNING,
        init="truth",
        strategy_options=HorizonOptions(delay_s=0.15, tau_vel_s=1e3, tau_pos_s=1e3),
    )
    err_tight = metrics(tight, LOG.truth)["position_rmse_m"]
    err_loose = metrics(loose, LOG.truth)["position_rmse_m"]
    assert err_tight < err_loose


def test_bad_options_are_refused() -> None:
    f = make_filter("ekf", TUNING)
    with pytest.raises(OosmError, match="delay_s"):
        make_strategy("horizon", f, Gate(TUNING.gate), HorizonOptions(delay_s=1.0, horizon_s=0.5))
    with pytest.raises(OosmError, match="time constants"):
        make_strategy("horizon", f, Gate(TUNING.gate), HorizonOptions(tau_vel_s=0.0))
