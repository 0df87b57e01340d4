"""Physics checks that would catch a wrong simulator."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from estwork.conventions import quat_to_rotmat_single
from estwork.sim.dynamics import Firefly, integrate
from estwork.vehicle import VehicleParams, allocation_matrix, hover_rotor_speed

VP = VehicleParams()
FF = Firefly(VP)


def _state(w: float) -> np.ndarray:
    s = np.zeros(19)
    s[2] = 1.0
    s[9] = 1.0
    s[13:] = w
    return s


def _fly(s: np.ndarray, w_cmd: np.ndarray, seconds: float, wind: np.ndarray | None = None) -> np.ndarray:
    wind = np.zeros(3) if wind is None else wind
    return integrate(s, w_cmd, wind, np.zeros(3), 0.001, round(seconds * 1000), FF.constants, FF.rotors)


def test_hover_rotor_speed_holds_the_vehicle() -> None:
    w = hover_rotor_speed(VP)
    assert w == pytest.approx(np.sqrt(1.56779 * 9.81 / (6 * 8.54858e-6)))
    assert w == pytest.approx(547.59, abs=0.01)
    s = _fly(_state(w), np.full(6, w), 2.0)
    np.testing.assert_allclose(s[0:3], [0.0, 0.0, 1.0], atol=1e-9)
    np.testing.assert_allclose(s[3:6], 0.0, atol=1e-9)


def test_allocation_times_its_inverse_is_the_identity() -> None:
    A = allocation_matrix(VP)
    assert A.shape == (4, 6)
    pinv = A.T @ np.linalg.inv(A @ A.T)
    np.testing.assert_allclose(A @ pinv, np.eye(4), atol=1e-12)
    # the seed's matrix: diag(b l, b l, d, b) times the sign pattern
    s, c = np.sin(np.pi / 6), np.cos(np.pi / 6)
    pattern = np.array(
        [[s, 1, s, -s, -1, -s], [-c, 0, c, c, 0, -c], [-1, 1, -1, 1, -1, 1], [1, 1, 1, 1, 1, 1]]
    )
    K = np.diag([8.54858e-6 * 0.215, 8.54858e-6 * 0.215, 8.54858e-6 * 0.016, 8.54858e-6])
    np.testing.assert_allclose(A, K @ pattern, atol=1e-18)


def test_free_fall_with_motors_off_falls_at_g() -> None:
    s = _state(0.0)
    out = _fly(s, np.zeros(6), 1.0)
    assert out[2] == pytest.approx(1.0 - 0.5 * 9.81, abs=1e-9)
    assert out[5] == pytest.approx(-9.81, abs=1e-9)


def test_a_pure_yaw_torque_yaws_without_tilting() -> None:
    A = allocation_matrix(VP)
    pinv = A.T @ np.linalg.inv(A @ A.T)
    thrust = 1.56779 * 9.81
    w2 = pinv @ np.array([0.0, 0.0, 0.02, thrust])
    w = np.sqrt(w2)
    s = _fly(_state(hover_rotor_speed(VP)), w, 1.0)
    R = quat_to_rotmat_single(s[6:10])
    yaw = np.arctan2(R[1, 0], R[0, 0])
    assert abs(yaw) > 0.05
    assert abs(R[2, 0]) < 1e-9 and abs(R[2, 1]) < 1e-9  # body z still vertical
    assert s[12] > 0 and abs(s[10]) < 1e-9 and abs(s[11]) < 1e-9


def test_motors_follow_commands_with_separate_up_and_down_time_constants() -> None:
    w = hover_rotor_speed(VP)
    up = _fly(_state(w), np.full(6, w + 100.0), 0.025)
    down = _fly(_state(w), np.full(6, w - 100.0), 0.025)
    # 25 ms is two time constants up (0.0125 s) and one down (0.025 s)
    assert up[13] - w == pytest.approx(100 * (1 - np.exp(-2)), rel=1e-4)
    assert w - down[13] == pytest.approx(100 * (1 - np.exp(-1)), rel=1e-4)
    capped = _fly(_state(w), np.full(6, 2000.0), 1.0)
    assert capped[13] == pytest.approx(838.0, rel=1e-4)


def test_rotor_drag_opposes_air_relative_velocity() -> None:
    w = hover_rotor_speed(VP)
    s = _state(w)
    s[3] = 1.0  # flying +x at 1 m/s in still air
    out = integrate(s, np.full(6, w), np.zeros(3), np.zeros(3), 0.001, 10, FF.constants, FF.rotors)
    decel = (out[3] - 1.0) / 0.01
    assert decel == pytest.approx(-6 * w * 8.06428e-5 / 1.56779, rel=1e-3)
    # the same air speed as wind: no relative motion, no drag
    calm = integrate(s, np.full(6, w), np.zeros(3), np.array([1.0, 0, 0]), 0.001, 10, FF.constants, FF.rotors)
    assert calm[3] == pytest.approx(1.0, abs=1e-9)


def test_quaternion_stays_unit_under_fast_rotation() -> None:
    s = _state(hover_rotor_speed(VP))
    s[10:13] = [5.0, -3.0, 8.0]
    out = integrate(s, np.zeros(6), np.zeros(3), np.zeros(3), 0.001, 3000, FF.constants, FF.rotors)
    assert abs(np.linalg.norm(out[6:10]) - 1) < 1e-12


def test_bad_vehicle_values_are_refused() -> None:
    with pytest.raises(ValueError, match="mass_kg must be positive"):
        replace(VP, mass_kg=-1.0)
