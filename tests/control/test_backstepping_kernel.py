"""The compiled backstepping step against its numpy formulation, bit for bit."""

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


def _same_command(a: Command, b: Command) -> None:
    np.testing.assert_array_equal(a.rotor_speeds_radps, b.rotor_speeds_radps, strict=True)
    got = (a.thrust_n, a.roll_rad, a.pitch_rad, a.yaw_rate_radps)
    want = (b.thrust_n, b.roll_rad, b.pitch_rad, b.yaw_rate_radps)
    assert np.array_equal(np.array(got, dtype=np.float64), np.array(want, dtype=np.float64))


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
        np.testing.assert_array_equal(fast.chi, ref_ctrl.chi)
    fast.reset()
    ref_ctrl.reset()
    np.testing.assert_array_equal(fast.chi, np.zeros(3))


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_a_whole_flight_of_each_scenario_equals_the_numpy_controller(name: str) -> None:
    sc = load_scenario(name)
    assert sc.controller.kind == "backstepping"
    fast = simulate(sc)
    slow = simulate(sc, controller=NumpyBackstepping(sc.controller, sc.vehicle))
    pd.testing.assert_frame_equal(fast.flight, slow.flight, check_exact=True)
    pd.testing.assert_frame_equal(fast.log.imu, slow.log.imu, check_exact=True)


def test_a_closed_loop_flight_equals_the_numpy_controller(monkeypatch: pytest.MonkeyPatch) -> None:
    from estwork.control.gain_files import load_gains
    from estwork.sim import closed_loop

    sc = replace(load_scenario("t3_3_gust"), duration_s=45.0)
    gains = load_gains("t3_3_gust_ekf_reprocess")
    fast = closed_loop.fly(sc, gains)
    monkeypatch.setattr(closed_loop, "make_controller", NumpyBackstepping)
    slow = closed_loop.fly(sc, gains)
    pd.testing.assert_frame_equal(fast.sim.flight, slow.sim.flight, check_exact=True)
    pd.testing.assert_frame_equal(fast.attitude, slow.attitude, check_exact=True)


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
        np.testing.assert_array_equal(p_w, np.array([r.p_w for r in want]), strict=True)
        np.testing.assert_array_equal(v_w, np.array([r.v_w for r in want]), strict=True)
        np.testing.assert_array_equal(a_w, np.array([r.a_w for r in want]), strict=True)
    wind = Wind(sc.wind)
    np.testing.assert_array_equal(wind.force_table_w(t_s), np.array([wind.force_w(float(t)) for t in t_s]))
