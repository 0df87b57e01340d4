"""The closed loop's compiled steps against their numpy formulation, to roundoff.

The compiled steps follow numpy's evaluation order (see :mod:`estwork.control.numpy_order`), so on
the machines it was written for they give the same floats; a BLAS or libm that rounds otherwise
may differ in the last bits, hence the tolerances: :data:`ROUNDOFF` per step, :data:`FLIGHT` over
a whole flight.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from estwork.cli.fly import divergence_check
from estwork.control.gain_files import ControlGains, load_gains
from estwork.control.imu_attitude import ImuAttitude, ImuAttitudeParams
from estwork.conventions import quat_exp_single
from estwork.sim import closed_loop, load_scenario
from estwork.sim.closed_loop import _imu_sample, _ImuErrors
from estwork.sim.simulate import simulate
from tests.control.reference_backstepping import NumpyBackstepping
from tests.control.reference_imu import NumpyImuAttitude, numpy_imu_sample

PREFILTERS = [
    ImuAttitudeParams(),
    ImuAttitudeParams(attitude_gain_per_s=1.0),
    ImuAttitudeParams(attitude_gain_per_s=2.5, bias_gain_per_s2=0.25, rate_cutoff_hz=12.0),
    ImuAttitudeParams(rate_cutoff_hz=5.0),
]

ROUNDOFF = 1e-12
"""Tolerance of one compiled step against numpy (a few ulp of unit-sized values)."""
FLIGHT = 1e-9
"""Tolerance of a whole flight, where roundoff differences may grow."""


@pytest.mark.parametrize("params", PREFILTERS)
def test_the_imu_prefilter_equals_numpy(params: ImuAttitudeParams) -> None:
    """Slow and fast rotations (steps past π included), noisy and exact AHRS attitudes."""
    rng = np.random.default_rng(11)
    fast, slow = ImuAttitude(params), NumpyImuAttitude(params)
    q = np.array([0.0, 0.0, 0.0, 1.0])
    for k in range(4000):
        spread = (0.0, 1e-9, 0.05, 2.0, 400.0)[k % 5]
        omega = rng.normal(0.0, spread, 3)
        q_ahrs = quat_exp_single(rng.normal(0.0, 1.0, 3))
        if k % 7 == 0:
            q_ahrs = q
        fast.update(omega, q_ahrs, 0.01)
        slow.update(omega, q_ahrs, 0.01)
        np.testing.assert_allclose(fast.q_wb, slow.q_wb, rtol=ROUNDOFF, atol=ROUNDOFF)
        np.testing.assert_allclose(fast.b_g, slow.b_g, rtol=ROUNDOFF, atol=ROUNDOFF)
        np.testing.assert_allclose(fast.omega_b, slow.omega_b, rtol=ROUNDOFF, atol=ROUNDOFF)
        q = fast.q_wb


def test_the_imu_sample_equals_numpy_over_a_flight_and_random_states() -> None:
    sc = replace(load_scenario("figure8"), duration_s=20.0)
    states = simulate(sc).flight
    cols = ["px", "py", "pz", "vx", "vy", "vz", "qx", "qy", "qz", "qw", "wx", "wy", "wz"]
    s_true = np.hstack([states[cols].to_numpy(), np.zeros((len(states), 6))])
    rng = np.random.default_rng(5)
    n = len(s_true) - 1
    err = _ImuErrors(sc, n, 0.01, rng)
    g_w = np.array([0.0, 0.0, -9.81])
    for j in range(n):
        got = _imu_sample(s_true[j], s_true[j + 1], j, err, 0.01, g_w)
        want = numpy_imu_sample(s_true[j], s_true[j + 1], j, err, 0.01, g_w)
        for a, b in zip(got, want, strict=True):
            np.testing.assert_allclose(a, b, rtol=ROUNDOFF, atol=ROUNDOFF)
    for j in range(n):  # unrelated attitudes, large velocity steps, exact zero-tilt cases
        s0, s1 = rng.normal(0.0, 3.0, 19), rng.normal(0.0, 3.0, 19)
        s0[6:10] /= np.linalg.norm(s0[6:10])
        s1[6:10] = s0[6:10] if j % 9 == 0 else s1[6:10] / np.linalg.norm(s1[6:10])
        got = _imu_sample(s0, s1, j, err, 0.01, g_w)
        want = numpy_imu_sample(s0, s1, j, err, 0.01, g_w)
        for a, b in zip(got, want, strict=True):
            np.testing.assert_allclose(a, b, rtol=ROUNDOFF, atol=ROUNDOFF)


def _numpy_loop(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(closed_loop, "make_controller", NumpyBackstepping)
    monkeypatch.setattr(closed_loop, "ImuAttitude", NumpyImuAttitude)
    monkeypatch.setattr(closed_loop, "_imu_sample", numpy_imu_sample)


@pytest.mark.parametrize(
    ("name", "gains_name", "duration_s"),
    [("t3_3_gust", "t3_3_gust_ekf_reprocess", 70.0), ("figure8", None, 30.0)],
)
def test_a_closed_loop_flight_equals_the_numpy_loop(
    monkeypatch: pytest.MonkeyPatch, name: str, gains_name: str | None, duration_s: float
) -> None:
    sc = replace(load_scenario(name), duration_s=duration_s)
    gains = load_gains(gains_name) if gains_name else ControlGains(controller=sc.controller)
    stop = divergence_check(sc.vehicle.max_rotor_speed_radps, 0.01)
    fast = closed_loop.fly(sc, gains, stop=stop)
    _numpy_loop(monkeypatch)
    slow = closed_loop.fly(sc, gains, stop=divergence_check(sc.vehicle.max_rotor_speed_radps, 0.01))
    assert fast.stopped == slow.stopped
    pd.testing.assert_frame_equal(
        fast.sim.flight, slow.sim.flight, check_exact=False, rtol=FLIGHT, atol=FLIGHT
    )
    pd.testing.assert_frame_equal(fast.attitude, slow.attitude, check_exact=False, rtol=FLIGHT, atol=FLIGHT)
    pd.testing.assert_frame_equal(
        fast.sim.log.imu, slow.sim.log.imu, check_exact=False, rtol=FLIGHT, atol=FLIGHT
    )
    assert fast.scores is not None and slow.scores is not None
    for got, want in zip(dataclasses.astuple(fast.scores), dataclasses.astuple(slow.scores), strict=True):
        assert (
            got == want
            if got is None or want is None
            else math.isclose(got, want, rel_tol=FLIGHT, abs_tol=FLIGHT)
        )
