"""``horizon``: its delayed filter is the stamp-ordered filter; its output predictor tracks it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from estwork.errors import OosmError
from estwork.eval import metrics
from estwork.filters import Filter, Tuning, make_filter
from estwork.filters.adapter import seed_ekf_adapter
from estwork.filters.base import ImuSample
from estwork.filters.layout import ATTITUDE, POSITION, VELOCITY
from estwork.io import Log
from estwork.oosm import Gate, HorizonOptions, make_strategy
from estwork.replay import replay
from estwork.replay.init import initial_covariance, initial_state
from estwork.replay.inputs import EVENT_IMU, prepare_inputs
from estwork.sim.kinematic import SyntheticSpec, synthetic_log

TUNING = Tuning(lever_arm_m=(0.03, -0.07, 0.1))
LOG = synthetic_log(SyntheticSpec(duration_s=4.0, pose_rate_hz=20.0), seed=5)  # lag 0.1 s


def _jittered(log: Log, seed: int) -> Log:
    """Random extra latency per message (0 … 60 ms), so messages overtake each other."""
    rng = np.random.default_rng(seed)
    pose = log.pose.copy()
    pose["t_recv_ns"] = pose["t_recv_ns"].to_numpy() + rng.integers(0, 60_000_000, len(pose))
    return Log(log.imu, pose, log.truth, log.meta)


ORIENTED = [("ekf", "attitude"), ("ekf", "force_aligned"), ("eskf", "attitude")]
"""Filters × ``imu_orientation`` (the output predictor carries the ekf's bias model too)."""


@pytest.mark.parametrize(("filter_name", "orientation"), ORIENTED)
def test_delayed_filter_equals_reprocess_at_the_horizon(filter_name: str, orientation: str) -> None:
    tuning = dataclasses.replace(TUNING, imu_orientation=orientation)
    ref = replay(LOG, make_filter(filter_name, tuning), "reprocess", tuning, init="truth")
    opts = HorizonOptions(delay_s=0.15)
    est = replay(
        LOG, make_filter(filter_name, tuning), "horizon", tuning, init="truth", strategy_options=opts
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


def _fixed_bias_tuning(filter_name: str) -> Tuning:
    """Biases that never change (no random walk, no initial uncertainty): the predictor's samples
    were integrated with the biases the filter still has."""
    proc = dataclasses.replace(
        TUNING.process, accel_bias_rw_mps3_per_rthz=0.0, gyro_bias_rw_radps2_per_rthz=0.0
    )
    n = {"ekf": 9, "adapter": 9, "eskf": 15}[filter_name]
    p0 = [1e-4] * 3 + [1e-3] * 3 + ([1e-4] * 3 if n == 15 else []) + [0.0] * (n - 6 - (3 if n == 15 else 0))
    return dataclasses.replace(
        TUNING, process=proc, initial=dataclasses.replace(TUNING.initial, p0_var=tuple(p0))
    )


def _filter(name: str, tuning: Tuning) -> Filter:
    """A built-in filter, or ``adapter``: the seed model as user functions, of no built-in family."""
    if name != "adapter":
        return make_filter(name, tuning)
    filt = seed_ekf_adapter(tuning)
    filt.tuning = None  # as a user's model: the predictor knows no F, Q for it
    return filt


@pytest.mark.parametrize(
    ("filter_name", "orientation", "delay_s"),
    [
        *((f, o, 0.1) for f, o in ORIENTED),
        ("ekf", "attitude", 0.9),
        ("eskf", "attitude", 0.9),
        ("adapter", "attitude", 0.1),
        ("adapter", "attitude", 0.9),
    ],
)
def test_full_correction_is_the_delayed_filter_propagated_with_its_own_predict(
    filter_name: str, orientation: str, delay_s: float
) -> None:
    # every event of a fast log through horizon by hand; after each IMU sample the online state must be
    # the delayed filter's state carried through the buffered samples by a copy of the filter itself
    # (0.9 s: a window of 180 samples, beyond the predictor's first 128 rows, compacted as it moves)
    log = synthetic_log(SyntheticSpec(duration_s=2.0 + delay_s, omega_radps=2.0, radius_m=1.5), seed=3)
    tuning = dataclasses.replace(_fixed_bias_tuning(filter_name), imu_orientation=orientation)
    filt = _filter(filter_name, tuning)
    inputs = prepare_inputs(log)
    t0 = inputs.t0_ns
    filt.initialize(initial_state(filt, log, tuning, "truth", t0), initial_covariance(filt, tuning), t0)
    options = HorizonOptions(horizon_s=max(0.5, delay_s + 0.05), delay_s=delay_s)
    strategy = make_strategy("horizon", filt, Gate(tuning.gate), options)
    shadow = _filter(filter_name, tuning)  # the same filter, restored to the delayed one's state
    shadow.initialize(initial_state(filt, log, tuning, "truth", t0), initial_covariance(filt, tuning), t0)
    b = filt.blocks
    seen: list[ImuSample] = []
    checked = 0
    worst_p_rel = 0.0
    for kind, i in zip(inputs.event_kind, inputs.event_index, strict=True):
        if kind != EVENT_IMU:
            strategy.on_measurement(inputs.measurement(int(i)))
            continue
        imu = inputs.imu_sample(int(i))
        if imu.t_ns <= t0:
            continue
        strategy.on_imu(imu)
        seen.append(imu)
        online = strategy.estimate()
        shadow.restore(filt.snapshot())
        for sample in seen:
            if sample.t_ns > shadow.t_ns:
                shadow.predict(sample)
        ref = shadow.estimate()
        assert ref.t_ns == online.t_ns == imu.t_ns
        for block in (POSITION, VELOCITY) + ((ATTITUDE,) if ATTITUDE in b else ()):
            np.testing.assert_allclose(online.x[b[block]], ref.x[b[block]], rtol=0, atol=1e-9)
        if filter_name == "adapter":  # no model to carry it with: the delayed filter's covariance
            np.testing.assert_array_equal(online.P, filt.estimate().P)
        else:
            scale = np.sqrt(np.outer(np.diag(ref.P), np.diag(ref.P)))
            rel = np.abs(online.P - ref.P) / np.maximum(scale, 1e-30)
            worst_p_rel = max(worst_p_rel, float(np.max(rel)))
        checked += shadow.t_ns > filt.t_ns  # the filter is behind: something was propagated
        seen = [s for s in seen if s.t_ns > filt.t_ns]
    assert checked > 0.8 * len(inputs.imu_t_ns)
    assert strategy.counts.applied > 30
    # the covariance is carried with F evaluated along the predictor's states as they were then
    assert worst_p_rel < (1e-2 if delay_s < 0.5 else 3e-2)


def test_a_measurement_later_than_the_delay_rewinds_so_the_filter_stays_stamp_ordered() -> None:
    # delay_s 0: the first measurement, and under jitter every new largest lag, arrives later than the
    # delay; the filter goes back to its stamp instead of fusing it late
    log = _jittered(LOG, 11)
    ref = replay(log, make_filter("eskf", TUNING), "reprocess", TUNING, init="truth")
    est = replay(log, make_filter("eskf", TUNING), "horizon", TUNING, init="truth")
    assert est.filtered is not None and ref.filtered is not None
    common = est.filtered.index.intersection(ref.filtered.index)
    assert len(common) == len(est.filtered) > 0.9 * len(log.imu)
    np.testing.assert_allclose(
        est.filtered.loc[common].to_numpy(), ref.filtered.loc[common].to_numpy(), rtol=0, atol=1e-9
    )
    # the filter ends one delay (at most 0.16 s here) behind: what it never reached is too late
    tail = int((log.pose.index > log.imu.index[-1] - 160_000_000).sum())
    assert est.stats.updates_too_late <= tail
    assert est.stats.updates_applied + est.stats.updates_too_late == len(log.pose)
    assert len(est.innovations) == est.stats.updates_applied  # a rerun update is not reported twice


def test_online_error_on_a_fast_trajectory_is_within_1_3_of_reprocess() -> None:
    log = synthetic_log(SyntheticSpec(duration_s=5.0, omega_radps=2.0, radius_m=1.5), seed=11)
    tuning = Tuning(lever_arm_m=SyntheticSpec().p_bs_m)
    ref = metrics(replay(log, make_filter("eskf", tuning), "reprocess", tuning, init="truth"), log.truth)
    est = metrics(replay(log, make_filter("eskf", tuning), "horizon", tuning, init="truth"), log.truth)
    assert est["position_rmse_m"] <= 1.3 * ref["position_rmse_m"]
