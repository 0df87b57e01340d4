"""One conformance suite over every registered delay strategy (Stone Soup style)."""

from __future__ import annotations

from dataclasses import fields

import numpy as np
import pytest

from estwork.errors import OosmError
from estwork.filters import Tuning, make_filter
from estwork.io import Log
from estwork.oosm import STRATEGIES, Gate, make_strategy, pick_options, strategy_names, strategy_options
from estwork.replay import replay
from estwork.sim.kinematic import SyntheticSpec, synthetic_log

TUNING = Tuning(lever_arm_m=(0.03, -0.07, 0.1))
LOG = synthetic_log(SyntheticSpec(duration_s=3.0, pose_rate_hz=20.0), seed=3)
NAMES = strategy_names()


def _on_time(log: Log) -> Log:
    pose = log.pose.copy()
    pose["t_recv_ns"] = pose.index.to_numpy()
    return Log(log.imu, pose, log.truth, log.meta)


@pytest.mark.parametrize("name", NAMES, ids=NAMES)
def test_every_imu_step_gets_a_finite_online_estimate(name: str) -> None:
    est = replay(LOG, make_filter("ekf", TUNING), name, TUNING, init="truth")
    assert len(est.states) == len(LOG.imu)
    assert np.isfinite(est.states.to_numpy()).all()
    assert est.stats["imu_steps"] == len(LOG.imu) - 1
    assert est.strategy == name


@pytest.mark.parametrize("name", NAMES, ids=NAMES)
def test_every_measurement_is_accounted_for(name: str) -> None:
    est = replay(LOG, make_filter("eskf", TUNING), name, TUNING, init="truth")
    s = est.stats
    total = s["updates_applied"] + s["updates_gated"] + s["updates_dropped"] + s["updates_too_late"]
    assert total == len(LOG.pose)
    assert int(est.innovations["accepted"].sum()) <= s["updates_applied"] + s["updates_gated"]


@pytest.mark.parametrize("name", NAMES, ids=NAMES)
def test_compensated_states_come_exactly_from_strategies_that_declare_them(name: str) -> None:
    est = replay(LOG, make_filter("ekf", TUNING), name, TUNING, init="truth")
    declared = STRATEGIES[name].produces_compensated
    assert (est.filtered is not None) == declared
    if est.filtered is not None:
        assert list(est.filtered.columns) == list(est.states.columns)
        assert est.filtered.index.is_monotonic_increasing and est.filtered.index.is_unique


@pytest.mark.parametrize("name", NAMES, ids=NAMES)
def test_with_measurements_on_time_every_strategy_is_the_on_time_filter(name: str) -> None:
    log = _on_time(LOG)  # stamps on the IMU grid, no delay: nothing to compensate
    ref = replay(log, make_filter("ekf", TUNING), "naive", TUNING, init="truth")
    est = replay(log, make_filter("ekf", TUNING), name, TUNING, init="truth")
    np.testing.assert_allclose(est.states.to_numpy(), ref.states.to_numpy(), rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", NAMES, ids=NAMES)
def test_the_same_inputs_repeat_bit_for_bit(name: str) -> None:
    a = replay(LOG, make_filter("eskf", TUNING), name, TUNING, init="truth")
    b = replay(LOG, make_filter("eskf", TUNING), name, TUNING, init="truth")
    assert a.states.equals(b.states) and a.innovations.equals(b.innovations)


@pytest.mark.parametrize("name", NAMES, ids=NAMES)
def test_options_are_typed_have_defaults_and_reject_unknown_keys(name: str) -> None:
    entry = STRATEGIES[name]
    options = strategy_options(name)
    assert isinstance(options, entry.options)
    flags = {"horizon_s": 3.0, "tolerance_s": 0.5, "delay_s": 0.2, "tau_vel_s": 0.3, "tau_pos_s": 0.4}
    assert pick_options(name, {**flags, "unrelated": 1}) == entry.options(
        **{f.name: flags[f.name] for f in fields(entry.options)}
    )
    with pytest.raises(OosmError, match=r"takes no option \['bogus_s'\]"):
        strategy_options(name, {"bogus_s": 1.0})
    f = make_filter("ekf", TUNING)
    assert make_strategy(name, f, Gate(TUNING.gate), options).name == name
