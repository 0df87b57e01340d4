"""One conformance suite over every registered filter."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from estwork.filters import Filter, ImuSample, Measurement, Tuning, make_filter, names
from estwork.filters.adapter import seed_ekf_adapter
from estwork.filters.layout import BLOCK_NAMES
from estwork.filters.tuning import InitialTuning
from estwork.replay import replay
from estwork.replay.init import initial_covariance, initial_state
from estwork.sim.kinematic import SyntheticSpec, synthetic_log

LOG = synthetic_log(SyntheticSpec(duration_s=3.0), seed=5)
TUNING = Tuning(lever_arm_m=(0.03, -0.07, 0.1))
ADAPTER = "filterpy-adapter"  # a user's filterpy filter through FilterpyAdapter
CASES = (*names(), ADAPTER)


def _make(name: str) -> Filter:
    return seed_ekf_adapter(TUNING) if name == ADAPTER else make_filter(name, TUNING)


def _start(name: str) -> Filter:
    f = _make(name)
    t0 = int(LOG.imu.index[0])
    f.initialize(initial_state(f, LOG, TUNING, "truth", t0), initial_covariance(f, TUNING), t0)
    return f


def _samples(n: int) -> list[ImuSample]:
    imu = LOG.imu.iloc[1 : n + 1]
    return [
        ImuSample(
            int(t),
            r[["wx", "wy", "wz"]].to_numpy(),
            r[["ax", "ay", "az"]].to_numpy(),
            r[["qx", "qy", "qz", "qw"]].to_numpy(),
        )
        for t, r in imu.iterrows()
    ]


def _measurement(k: int) -> Measurement:
    r = LOG.pose.iloc[k]
    return Measurement(
        int(LOG.pose.index[k]),
        int(r["t_recv_ns"]),
        r[["px", "py", "pz"]].to_numpy(),
        r[["qx", "qy", "qz", "qw"]].to_numpy(),
    )


@pytest.mark.parametrize("name", CASES, ids=CASES)
def test_shapes_and_names_hold(name: str) -> None:
    f = _start(name)
    est = f.estimate()
    assert est.x.shape == (len(f.state_names),)
    assert est.P.shape == (len(f.cov_names), len(f.cov_names))
    assert f.state_names[:6] == ("px", "py", "pz", "vx", "vy", "vz")
    assert f.measurement_dim(_measurement(0)) in (3, 6)


@pytest.mark.parametrize("name", CASES, ids=CASES)
def test_covariance_stays_symmetric_positive_definite(name: str) -> None:
    f = _start(name)
    samples = _samples(300)
    k = 0
    for i, imu in enumerate(samples):
        f.predict(imu)
        if i % 10 == 9:
            z = _measurement(k)
            if z.t_ns <= f.t_ns:
                f.update(z)
            k += 1
        P = f.estimate().P
        np.testing.assert_allclose(P, P.T, atol=1e-12 * max(1.0, float(np.abs(P).max())))
        assert np.linalg.eigvalsh((P + P.T) / 2).min() > 0


@pytest.mark.parametrize("name", CASES, ids=CASES)
def test_snapshot_restore_round_trips_exactly(name: str) -> None:
    f = _start(name)
    samples = _samples(20)
    for imu in samples[:10]:
        f.predict(imu)
    snap = f.snapshot()
    before = f.estimate()
    for imu in samples[10:]:
        f.predict(imu)
    f.update(_measurement(1))
    f.restore(snap)
    again = f.estimate()
    np.testing.assert_array_equal(again.x, before.x)
    np.testing.assert_array_equal(again.P, before.P)
    assert again.t_ns == before.t_ns
    f.restore(snap)  # restoring twice is the same
    for imu in samples[10:]:
        f.predict(imu)
    first = f.estimate()
    f.restore(snap)
    for imu in samples[10:]:
        f.predict(imu)
    np.testing.assert_array_equal(f.estimate().x, first.x)


@pytest.mark.parametrize("name", CASES, ids=CASES)
def test_the_same_inputs_repeat_bit_for_bit(name: str) -> None:
    a = replay(LOG, _make(name), "reprocess", TUNING, init="truth")
    b = replay(LOG, _make(name), "reprocess", TUNING, init="truth")
    assert a.states.equals(b.states)
    assert a.innovations.equals(b.innovations)


@pytest.mark.parametrize("name", CASES, ids=CASES)
def test_predicting_backwards_or_before_initialize_is_an_error(name: str) -> None:
    from estwork.errors import FilterError, NotInitializedError

    f = _make(name)
    with pytest.raises(NotInitializedError, match="before initialize"):
        f.predict(_samples(1)[0])
    f = _start(name)
    with pytest.raises(FilterError, match="backwards"):
        f.predict(ImuSample(f.t_ns - 1, np.zeros(3), np.zeros(3), np.array([0.0, 0, 0, 1])))


@pytest.mark.parametrize("name", CASES, ids=CASES)
def test_blocks_name_the_entries_they_slice(name: str) -> None:
    f = _make(name)
    assert set(f.blocks) <= set(BLOCK_NAMES) and {"position", "velocity"} <= set(f.blocks)
    assert set(f.cov_blocks) == set(f.blocks)
    assert f.state_names[f.blocks["position"]] == ("px", "py", "pz")
    assert f.cov_names[f.cov_blocks["velocity"]] == ("vx", "vy", "vz")
    covered = sorted(i for rows in f.blocks.values() for i in range(len(f.state_names))[rows])
    assert covered == list(range(len(f.state_names)))  # built-in layouts are all blocks


@pytest.mark.parametrize("name", CASES, ids=CASES)
def test_inflating_the_covariance_adds_to_P_and_keeps_the_state(name: str) -> None:
    f = _start(name)
    for imu in _samples(5):
        f.predict(imu)
    before = f.estimate()
    m = len(f.cov_names)
    f.inflate_covariance(np.eye(m) * 0.5)
    after = f.estimate()
    np.testing.assert_array_equal(after.x, before.x)
    np.testing.assert_allclose(after.P, before.P + np.eye(m) * 0.5, rtol=0, atol=1e-15)
    assert after.t_ns == before.t_ns
    f.update(_measurement(0))  # and the filter goes on from the inflated P
    assert np.linalg.eigvalsh(f.estimate().P).min() > 0


def test_unknown_filter_names_list_the_valid_ones() -> None:
    from estwork.errors import FilterError

    with pytest.raises(FilterError, match=r"Unknown filter 'kalman'; choose one of \['ekf'"):
        make_filter("kalman")


def test_tuning_x0_of_the_wrong_size_is_an_error() -> None:
    from estwork.errors import FilterError

    bad = replace(TUNING, initial=InitialTuning(x0=(0.0,) * 5))
    f = make_filter("eskf", bad)
    with pytest.raises(FilterError, match="x0 has 5 values; filter 'eskf' needs 16"):
        initial_state(f, LOG, bad, None, int(LOG.imu.index[0]))
