"""Delay strategies: exact reprocessing, drop and naive counts, the horizon, the gate."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from estwork.errors import OosmError
from estwork.filters import Measurement, Tuning, make_filter, names
from estwork.filters.tuning import GateTuning, MeasurementTuning
from estwork.io import Log
from estwork.io.schema import make_frame
from estwork.oosm import Gate, make_strategy, widen_covariance
from estwork.replay import replay
from estwork.sim.kinematic import SyntheticSpec, synthetic_log

TUNING = Tuning(lever_arm_m=(0.03, -0.07, 0.1))
BASE = synthetic_log(SyntheticSpec(duration_s=4.0, pose_rate_hz=20.0), seed=9)


def _with_arrivals(log: Log, recv_ns: np.ndarray) -> Log:
    pose = log.pose.copy()
    pose["t_recv_ns"] = recv_ns
    return Log(log.imu, pose, log.truth, log.meta)


def _shuffled(log: Log, seed: int = 0) -> Log:
    """Poses arriving 20 to 400 ms late in random order (and some off the IMU grid)."""
    rng = np.random.default_rng(seed)
    pose = log.pose.copy()
    t = pose.index.to_numpy() + rng.integers(0, 5_000_000, len(pose))  # between IMU stamps
    pose.index = t
    pose.index.name = "t_ns"
    recv = t + rng.integers(20_000_000, 400_000_000, len(t))
    pose["t_recv_ns"] = recv
    return Log(log.imu, pose, log.truth, log.meta)


@pytest.mark.parametrize("name", names(), ids=names())
def test_reprocess_of_late_shuffled_measurements_equals_stamp_order(name: str) -> None:
    late = _shuffled(BASE)
    on_time = _with_arrivals(late, late.pose.index.to_numpy())
    assert (
        np.diff(late.pose["t_recv_ns"].to_numpy()[np.argsort(late.pose["t_recv_ns"].to_numpy())]) >= 0
    ).all()
    a = replay(
        late,
        make_filter(name, TUNING),
        "reprocess",
        TUNING,
        init="truth",
        strategy_options={"horizon_s": 5.0},
    )
    b = replay(
        on_time,
        make_filter(name, TUNING),
        "reprocess",
        TUNING,
        init="truth",
        strategy_options={"horizon_s": 5.0},
    )
    assert a.filtered is not None and b.filtered is not None
    cols = list(a.filtered.columns)
    np.testing.assert_allclose(a.filtered[cols].to_numpy(), b.filtered[cols].to_numpy(), rtol=0, atol=1e-9)
    assert a.stats["updates_applied"] == b.stats["updates_applied"] == len(BASE.pose)
    assert a.stats["reprocessed_steps"] > 0 and b.stats["reprocessed_steps"] == 0
    # online estimates differ: the late run had less information at the time
    assert not np.allclose(a.states["px"].to_numpy(), b.states["px"].to_numpy(), atol=1e-9)


def test_measurements_older_than_the_horizon_are_counted_not_applied() -> None:
    late = _with_arrivals(BASE, BASE.pose.index.to_numpy() + 300_000_000)
    est = replay(
        late,
        make_filter("eskf", TUNING),
        "reprocess",
        TUNING,
        init="truth",
        strategy_options={"horizon_s": 0.2},
    )
    t_imu = BASE.imu.index.to_numpy()
    recv = late.pose["t_recv_ns"].to_numpy()
    filter_time = t_imu[np.searchsorted(t_imu, np.minimum(recv, t_imu[-1]), side="right") - 1]
    expected = int(np.sum(filter_time - late.pose.index.to_numpy() > 200_000_000))
    assert expected > 60
    assert est.stats["updates_too_late"] == expected
    assert est.stats["updates_applied"] == len(BASE.pose) - expected


def test_drop_discards_late_and_naive_applies_everything() -> None:
    late = _with_arrivals(BASE, BASE.pose.index.to_numpy() + 100_000_000)
    dropped = replay(
        late,
        make_filter("eskf", TUNING),
        "drop",
        TUNING,
        init="truth",
        strategy_options={"tolerance_s": 0.05},
    )
    assert (
        dropped.stats["updates_dropped"] == len(BASE.pose) - 1
    )  # the first arrives before the filter moved on
    naive = replay(late, make_filter("eskf", TUNING), "naive", TUNING, init="truth")
    assert naive.stats["updates_applied"] == len(BASE.pose)


def test_reprocess_beats_naive_on_delayed_poses() -> None:
    truth = BASE.truth
    assert truth is not None
    errs = {}
    for strategy in ("naive", "reprocess"):
        est = replay(BASE, make_filter("eskf", TUNING), strategy, TUNING, init="truth")
        t = truth.reindex(est.states.index)
        errs[strategy] = np.sqrt(
            np.mean(
                np.sum(
                    (est.states[["px", "py", "pz"]].to_numpy() - t[["px", "py", "pz"]].to_numpy()) ** 2,
                    axis=1,
                )
            )
        )
    assert errs["reprocess"] < 0.5 * errs["naive"]


def test_unknown_strategy_lists_the_valid_ones() -> None:
    f = make_filter("eskf", TUNING)
    with pytest.raises(
        OosmError,
        match=(
            r"Unknown delay strategy 'later'; choose one of "
            r"\['drop', 'horizon', 'larsen', 'naive', 'reprocess', 'retrodict'\]"
        ),
    ):
        make_strategy("later", f, Gate(TUNING.gate))


def test_a_strict_gate_never_locks_the_filter_out() -> None:
    """A filter started 3 m off with a strict gate rejects everything, then re-admits and recovers."""
    strict = replace(
        TUNING, gate=GateTuning(enabled=True, probability=0.99, max_rejections=5, max_gap_s=10.0)
    )
    log = BASE
    truth = log.truth
    assert truth is not None
    shifted = truth.copy()
    shifted["px"] += 3.0
    wrong = Log(log.imu, log.pose, shifted, log.meta)
    est = replay(wrong, make_filter("eskf", strict), "reprocess", strict, init="truth")
    assert est.stats["updates_gated"] >= 5
    assert est.stats["gate_readmissions"] >= 1
    t = truth.reindex(est.states.index)
    final_err = np.linalg.norm(
        est.states[["px", "py", "pz"]].to_numpy()[-1] - t[["px", "py", "pz"]].to_numpy()[-1]
    )
    assert final_err < 0.05


def test_the_gate_rejects_an_outlier_and_counts_it() -> None:
    gated = replace(TUNING, gate=GateTuning(enabled=True, probability=0.999))
    pose = BASE.pose.copy()
    pose.iloc[40, pose.columns.get_loc("px")] += 1.0  # one wild measurement
    log = Log(
        BASE.imu,
        make_frame(pose.index.to_numpy(), {c: pose[c].to_numpy() for c in pose.columns}),
        BASE.truth,
        BASE.meta,
    )
    est = replay(log, make_filter("eskf", gated), "reprocess", gated, init="truth")
    assert est.stats["updates_gated"] >= 1
    assert not est.innovations["accepted"].iloc[40]


# an overconfident sensor model and a strict gate that re-admits after two rejections:
# decisions depend on the state, so a rerun must decide again to match stamp order
STRICT = replace(
    TUNING,
    measurement=MeasurementTuning(position_std_m=0.004),
    gate=GateTuning(enabled=True, probability=0.9, max_rejections=2, max_gap_s=0.25),
)


@pytest.mark.parametrize("name", names(), ids=names())
def test_reprocess_with_a_readmitting_gate_equals_stamp_order_decisions_included(name: str) -> None:
    late = _shuffled(BASE, seed=0)
    on_time = _with_arrivals(late, late.pose.index.to_numpy())
    runs = [
        replay(
            log,
            make_filter(name, STRICT),
            "reprocess",
            STRICT,
            init="truth",
            strategy_options={"horizon_s": 5.0},
        )
        for log in (late, on_time)
    ]
    a, b = runs
    assert a.filtered is not None and b.filtered is not None
    np.testing.assert_allclose(a.filtered.to_numpy(), b.filtered.to_numpy(), rtol=0, atol=1e-9)
    for key in ("updates_applied", "updates_gated", "gate_readmissions"):
        assert a.stats[key] == b.stats[key], key
    assert b.stats["updates_gated"] > 5 and b.stats["gate_readmissions"] > 2  # the gate did decide
    assert a.stats["updates_applied"] + a.stats["updates_gated"] == len(BASE.pose)


def test_readmission_widens_the_covariance_by_the_sensor_position_innovation() -> None:
    """The innovation is taken through h(x) (lever arm included), not against the body position."""
    f = make_filter("eskf", TUNING)
    t0 = int(BASE.imu.index[0])
    from estwork.replay.init import initial_covariance, initial_state

    f.initialize(initial_state(f, BASE, TUNING, "truth", t0), initial_covariance(f, TUNING), t0)
    h = f.predict_position(Measurement(t0, t0, np.zeros(3)))
    z = Measurement(t0, t0, h + np.array([0.3, -0.2, 0.1]))
    before = f.estimate()
    widen_covariance(f, z)
    after = f.estimate()
    np.testing.assert_array_equal(after.x, before.x)
    rows_p, rows_v = f.cov_blocks["position"], f.cov_blocks["velocity"]
    added = np.diag(after.P - before.P)
    np.testing.assert_allclose(added[rows_p], [0.09, 0.04, 0.01], rtol=1e-12)
    np.testing.assert_allclose(added[rows_v], [0.09, 0.04, 0.01], rtol=1e-12)
    assert np.count_nonzero(after.P - before.P) == 6
