"""The compiled backstepping step against its numpy formulation, to roundoff.

The compiled steps follow numpy's evaluation order (see :mod:`estwork.control.numpy_order`), so on
the machines it was written for they give the same floats; a BLAS or libm that rounds otherwise
may differ in the last bits, hence the tolerances: :data:`ROUNDOFF` per step, :data:`FLIGHT` over
a whole flight.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from estwork.control import BacksteppingController, Command, Reference, VehicleState
from estwork.control.params import ControllerParams
from estwork.sim import SHIPPED, load_scenario
from estwork.sim.simulate import simulate
from estwork.vehicle.params import VehicleParams
from tests.control.reference_backstepping import NumpyBackstepping

ROUNDOFF = 1e-12
"""Tolerance of one compiled step against numpy (a few ulp of unit-sized values)."""
FLIGHT = 1e-9
"""Tolerance of a whole flight, where roundoff differences may grow."""


def _same_command(a: Command, b: Command) -> None:
    np.testing.assert_allclose(a.rotor_speeds_radps, b.rotor_speeds_radps, rtol=ROUNDOFF, atol=ROUNDOFF)
    got = (a.thrust_n, a.roll_rad, a.pitch_rad, a.yaw_rate_radps)
    want = (b.thrust_n, b.roll_rad, b.pitch_rad, b.yaw_rate_radps)
    np.testing.assert_allclose(np.array(got), np.array(want), rtol=ROUNDOFF, atol=ROUNDOFF)


def _random_state(rng: np.random.Generator, spread: float) -> tuple[VehicleState, Reference]:
    q = rng.normal(size=4)
    q[:3] *= spread
    q /= np.linalg.norm(q)
    p_wb, v_wb, omega_b = (rng.normal(0.0, k * spread, 3) for k in (2.0, 3.0, 5.0))
    state = VehicleState(p_wb, v_wb, q, omega_b)
    yaw_ref = float(rng.uniform(-4.0, 4.0))
    ref = Reference(rng.normal(0.0, 2.0, 3), rng.normal(0.0, 1.0, 3), np.zeros(3), yaw_ref)
    return state, ref


@pytest.mark.parametrize("spread", [0.02, 0.3, 3.0])
def test_each_step_equals_numpy_on_random_states(spread: float) -> None:
    """Hover-like to wild states: tilt and thrust limits, motor saturation, yaw wrap-around."""
    rng = np.random.default_rng(7)
    gains = ControllerParams(yaw_gain=1.7, max_tilt_rad=0.4)
    vp = VehicleParams()
    fast, ref_ctrl = BacksteppingController(gains, vp), NumpyBackstepping(gains, vp)
    for _ in range(3000):
        state, ref = _random_state(rng, spread)
        _same_command(fast.command(state, ref, 0.01), ref_ctrl.command(state, ref, 0.01))
        np.testing.assert_allclose(fast.chi, ref_ctrl.chi, rtol=ROUNDOFF, atol=ROUNDOFF)
    fast.reset()
    ref_ctrl.reset()
    np.testing.assert_allclose(fast.chi, np.zeros(3), rtol=ROUNDOFF, atol=ROUNDOFF)


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_a_whole_flight_of_each_scenario_equals_the_numpy_controller(name: str) -> None:
    sc = load_scenario(name)
    assert sc.controller.kind == "backstepping"
    fast = simulate(sc)
    slow = simulate(sc, controller=NumpyBackstepping(sc.controller, sc.vehicle))
    pd.testing.assert_frame_equal(fast.flight, slow.flight, check_exact=False, rtol=FLIGHT, atol=FLIGHT)
    pd.testing.assert_frame_equal(fast.log.imu, slow.log.imu, check_exact=False, rtol=FLIGHT, atol=FLIGHT)


def test_a_closed_loop_flight_equals_the_numpy_controller(monkeypatch: pytest.MonkeyPatch) -> None:
    from estwork.control.gain_files import load_gains
    from estwork.sim import closed_loop

    sc = replace(load_scenario("t3_3_gust"), duration_s=45.0)
    gains = load_gains("t3_3_gust_ekf_reprocess")
    fast = closed_loop.fly(sc, gains)
    monkeypatch.setattr(closed_loop, "make_controller", NumpyBackstepping)
    slow = closed_loop.fly(sc, gains)
    pd.testing.assert_frame_equal(
        fast.sim.flight, slow.sim.flight, check_exact=False, rtol=FLIGHT, atol=FLIGHT
    )
    pd.testing.assert_frame_equal(fast.attitude, slow.attitude, check_exact=False, rtol=FLIGHT, atol=FLIGHT)


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_the_reference_and_wind_tables_equal_their_scalar_forms(name: str) -> None:
    from estwork.sim.reference import reference_at, reference_table
    from estwork.sim.wind import Wind

    sc = load_scenario(name)
    variants = [sc.reference, replace(sc.reference, kind="step_climb", period_s=0.7, step_m=0.3)]
    t_s = np.arange(round(sc.duration_s * 100) + 1, dtype=np.float64) * 0.01
    for ref_params in variants:
        p_w, v_w, a_w = reference_table(ref_params, t_s)
        want = [reference_at(ref_params, float(t)) for t in t_s]
        np.testing.assert_allclose(p_w, np.array([r.p_w for r in want]), rtol=ROUNDOFF, atol=ROUNDOFF)
        np.testing.assert_allclose(v_w, np.array([r.v_w for r in want]), rtol=ROUNDOFF, atol=ROUNDOFF)
        np.testing.assert_allclose(a_w, np.array([r.a_w for r in want]), rtol=ROUNDOFF, atol=ROUNDOFF)
    wind = Wind(sc.wind)
    np.testing.assert_allclose(
        wind.force_table_w(t_s), np.array([wind.force_w(float(t)) for t in t_s]), rtol=ROUNDOFF, atol=ROUNDOFF
    )
