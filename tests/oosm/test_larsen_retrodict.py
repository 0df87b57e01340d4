"""``larsen`` and ``retrodict``: their known properties against ``reprocess``."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from estwork.errors import OosmError
from estwork.eval import metrics
from estwork.filters import Filter, LinearizedFilter, Tuning, make_filter
from estwork.filters.adapter import seed_ekf_adapter
from estwork.filters.tuning import GateTuning
from estwork.io import Log
from estwork.oosm import Gate, larsen, make_strategy
from estwork.replay import replay
from estwork.sim.kinematic import SyntheticSpec, synthetic_log

TUNING = Tuning(lever_arm_m=(0.03, -0.07, 0.1))
ONE_CORRECTION = ("larsen", "retrodict")
# 10 Hz poses 50 ms late: no other measurement falls inside a delay
SPARSE = synthetic_log(SyntheticSpec(duration_s=3.0, pose_rate_hz=10.0, pose_delay_s=0.05), seed=5)
# 20 Hz poses 100 ms late: the next measurement is captured before the last one arrives
DENSE = synthetic_log(SyntheticSpec(duration_s=3.0, pose_rate_hz=20.0, pose_delay_s=0.1), seed=6)


def _run(log: Log, filt: Filter, strategy: str, tuning: Tuning = TUNING) -> tuple[np.ndarray, np.ndarray]:
    """Online states (with variances) of a replay, and the filter's final full covariance."""
    est = replay(log, filt, strategy, tuning, init="truth")
    return est.states.to_numpy(), filt.estimate().P


def _jittered(log: Log, seed: int, extra_s: float = 0.08) -> Log:
    """Every message 0 to ``extra_s`` later at random, so that messages overtake each other."""
    rng = np.random.default_rng(seed)
    pose = log.pose.copy()
    pose["t_recv_ns"] = pose["t_recv_ns"].to_numpy() + rng.integers(0, round(extra_s * 1e9), len(pose))
    return replace(log, pose=pose)


def _off_grid(log: Log) -> Log:
    """Stamps moved 2 ms off the IMU grid (between samples), the delay kept."""
    pose = log.pose.copy()
    pose.index = pose.index + 2_000_000
    pose.index.name = "t_ns"
    pose["t_recv_ns"] = pose["t_recv_ns"].to_numpy() + 2_000_000
    return replace(log, pose=pose)


@pytest.mark.parametrize("strategy", ONE_CORRECTION)
@pytest.mark.parametrize("filter_name", ["ekf", "ekf-lever", "adapter", "ekf force_aligned"])
def test_on_a_linear_model_without_measurements_inside_the_delay_one_correction_equals_reprocess(
    strategy: str, filter_name: str
) -> None:
    def build() -> Filter:
        if filter_name == "adapter":
            return seed_ekf_adapter(TUNING)
        if filter_name == "ekf force_aligned":  # still linear in x: B depends on R and f only
            return make_filter("ekf", replace(TUNING, imu_orientation="force_aligned"))
        return make_filter(filter_name, TUNING)

    x_ref, P_ref = _run(SPARSE, build(), "reprocess")
    x, P = _run(SPARSE, build(), strategy)
    np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(P, P_ref, rtol=1e-9, atol=1e-15)
    assert np.abs(x[:, 0] - x_ref[:, 0]).max() < 1e-9 < np.abs(x[:, 0] - x[0, 0]).max()


@pytest.mark.parametrize("strategy", ONE_CORRECTION)
def test_stamps_between_imu_samples_split_the_step_as_reprocess_does(strategy: str) -> None:
    tuning = replace(TUNING, process=replace(TUNING.process, accel_bias_rw_mps3_per_rthz=0.0))
    log = _off_grid(SPARSE)  # zero bias random walk: a split step's Q adds up to the whole step's
    x_ref, P_ref = _run(log, make_filter("ekf", tuning), "reprocess", tuning)
    x, P = _run(log, make_filter("ekf", tuning), strategy, tuning)
    np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(P, P_ref, rtol=1e-9, atol=1e-15)


def test_larsen_equals_reprocess_on_a_linear_model_when_arrivals_keep_stamp_order() -> None:
    x_ref, P_ref = _run(DENSE, make_filter("ekf", TUNING), "reprocess")
    x, P = _run(DENSE, make_filter("ekf", TUNING), "larsen")
    np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(P, P_ref, rtol=1e-9, atol=1e-15)


def test_larsen_without_a_cholesky_factor_of_s_forms_the_products_and_gives_the_same(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    x_ref, P_ref = _run(DENSE, make_filter("ekf", TUNING), "larsen")
    monkeypatch.setattr(larsen, "_cholesky", lambda S: None)
    x, P = _run(DENSE, make_filter("ekf", TUNING), "larsen")
    np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(P, P_ref, rtol=1e-9, atol=1e-15)


def test_retrodict_lumps_the_updates_inside_the_delay_and_stays_close_to_reprocess() -> None:
    x_ref, _ = _run(DENSE, make_filter("ekf", TUNING), "reprocess")
    x, _ = _run(DENSE, make_filter("ekf", TUNING), "retrodict")
    gap = np.abs(x[:, :3] - x_ref[:, :3]).max()
    assert 1e-9 < gap < 1e-4  # the Al1 approximation: not exact, far below the 1 cm noise


@pytest.mark.parametrize("strategy", ONE_CORRECTION)
def test_on_the_error_state_filter_one_correction_is_reprocess_to_first_order(strategy: str) -> None:
    ref = replay(SPARSE, make_filter("eskf", TUNING), "reprocess", TUNING, init="truth").states
    est = replay(SPARSE, make_filter("eskf", TUNING), strategy, TUNING, init="truth").states
    cols = ["px", "py", "pz"]
    assert np.abs(est[cols].to_numpy() - ref[cols].to_numpy()).max() < 1e-3


@pytest.mark.parametrize("strategy", ONE_CORRECTION)
@pytest.mark.parametrize("filter_name", ["ekf", "eskf"])
def test_with_messages_overtaking_each_other_neither_degrades_against_reprocess(
    strategy: str, filter_name: str
) -> None:
    log = _jittered(DENSE, seed=12)
    recv = log.pose["t_recv_ns"].to_numpy()
    assert (np.diff(recv) < 0).any()  # some messages do overtake
    rmse = {}
    for s in ("reprocess", strategy, "naive"):
        est = replay(log, make_filter(filter_name, TUNING), s, TUNING, init="truth")
        rmse[s] = float(metrics(est, log.truth)["position_rmse_m"])
        assert est.stats["updates_applied"] == len(log.pose)
    assert rmse[strategy] < 1.3 * rmse["reprocess"] < rmse["naive"]


@pytest.mark.parametrize("strategy", ONE_CORRECTION)
def test_an_outlier_is_gated_at_its_stamp_and_leaves_the_state_alone(strategy: str) -> None:
    tuning = replace(TUNING, gate=GateTuning(enabled=True, probability=0.999))
    pose = SPARSE.pose.copy()
    pose.iloc[12, pose.columns.get_loc("px")] += 5.0
    log = replace(SPARSE, pose=pose)
    est = replay(log, make_filter("ekf", tuning), strategy, tuning, init="truth")
    clean = replay(_drop_row(SPARSE, 12), make_filter("ekf", tuning), strategy, tuning, init="truth")
    assert est.stats["updates_gated"] == 1
    assert est.stats["updates_applied"] == len(pose) - 1
    np.testing.assert_allclose(est.states.to_numpy(), clean.states.to_numpy(), rtol=0, atol=1e-12)


def _drop_row(log: Log, i: int) -> Log:
    return replace(log, pose=log.pose.drop(log.pose.index[i]))


@pytest.mark.parametrize("strategy", ONE_CORRECTION)
def test_measurements_older_than_the_history_are_counted_too_late(strategy: str) -> None:
    late = SPARSE.pose.copy()
    late["t_recv_ns"] = late.index.to_numpy() + 300_000_000
    log = replace(SPARSE, pose=late)
    stats = {
        s: replay(
            log, make_filter("eskf", TUNING), s, TUNING, init="truth", strategy_options={"horizon_s": 0.2}
        ).stats
        for s in ("reprocess", strategy)
    }
    # all but the last two, which arrive after the last IMU sample, when the filter is still near them
    assert stats[strategy]["updates_too_late"] == stats["reprocess"]["updates_too_late"] == len(late) - 2
    assert stats[strategy]["updates_applied"] == stats["reprocess"]["updates_applied"] == 2


@pytest.mark.parametrize("strategy", ONE_CORRECTION)
@pytest.mark.parametrize("filter_name", ["ukf", "ukf-eskf"])
def test_unscented_filters_are_refused_at_start_up_with_the_filters_that_work(
    strategy: str, filter_name: str
) -> None:
    f = make_filter(filter_name, TUNING)
    assert not isinstance(f, LinearizedFilter)
    with pytest.raises(OosmError, match=rf"{strategy!r} needs a filter with linearised steps.*eskf"):
        make_strategy(strategy, f, Gate(TUNING.gate))


@pytest.mark.parametrize("filter_name", ["ekf", "ekf-nobias", "ekf-lever", "eskf"])
def test_the_ekf_family_offers_its_linearisation(filter_name: str) -> None:
    assert isinstance(make_filter(filter_name, TUNING), LinearizedFilter)
    assert isinstance(seed_ekf_adapter(TUNING), LinearizedFilter)
