"""Rigid-body dynamics of the hexacopter with first-order motors, integrated with RK4.

State ``s = [p_wb(3), v_wb(3), q_wb(4, x y z w), ω_wb_b(3), rotor speeds(6)]`` [m, m/s, -,
rad/s, rad/s].  Forces: rotor thrust ``b ω²`` along body z, rotor drag
``−c_d |ω_i| v⊥`` against the air-relative velocity perpendicular to the rotor axis
(RotorS' motor plugin), the wind force in the world, gravity.  Torques: thrust and drag
forces at the rotor positions, and the rotors' drag torque ``−dir_i · 0.016 · b ω_i²``.
Motors follow their (clamped) commands with separate up and down time constants.
The kernel is compiled with numba; the quaternion is renormalised after each step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from estwork.typing import FloatArray
from estwork.vehicle.params import VehicleParams

__all__ = ["Firefly", "integrate"]


@dataclass(frozen=True)
class Firefly:
    """Vehicle constants laid out for the compiled kernel."""

    params: VehicleParams

    @property
    def constants(self) -> FloatArray:
        """``[m, Jx, Jy, Jz, b, k_m, τ_up, τ_down, ω_max, c_d, g]``."""
        vp = self.params
        return np.array(
            [
                vp.mass_kg,
                *vp.inertia_kgm2,
                vp.thrust_constant,
                vp.moment_constant_m,
                vp.motor_time_constant_up_s,
                vp.motor_time_constant_down_s,
                vp.max_rotor_speed_radps,
                vp.rotor_drag_coefficient,
                vp.gravity_mps2,
            ]
        )

    @property
    def rotors(self) -> FloatArray:
        """Per rotor ``[x_b, y_b, direction]``, shape (n, 3)."""
        vp = self.params
        a = np.deg2rad(np.asarray(vp.rotor_angles_deg))
        return np.column_stack(
            [
                vp.arm_length_m * np.cos(a),
                vp.arm_length_m * np.sin(a),
                np.asarray(vp.rotor_directions, dtype=np.float64),
            ]
        )


@njit(cache=True)
def _deriv(
    s: FloatArray, w_cmd: FloatArray, f_wind: FloatArray, v_air: FloatArray, c: FloatArray, rotors: FloatArray
) -> FloatArray:  # pragma: no cover - compiled
    m, jx, jy, jz, b, km, tau_up, tau_down, w_max, cd, g = (
        c[0],
        c[1],
        c[2],
        c[3],
        c[4],
        c[5],
        c[6],
        c[7],
        c[8],
        c[9],
        c[10],
    )
    qx, qy, qz, qw = s[6], s[7], s[8], s[9]
    wx, wy, wz = s[10], s[11], s[12]
    r00 = 1 - 2 * (qy * qy + qz * qz)
    r01 = 2 * (qx * qy - qz * qw)
    r02 = 2 * (qx * qz + qy * qw)
    r10 = 2 * (qx * qy + qz * qw)
    r11 = 1 - 2 * (qx * qx + qz * qz)
    r12 = 2 * (qy * qz - qx * qw)
    r20 = 2 * (qx * qz - qy * qw)
    r21 = 2 * (qy * qz + qx * qw)
    r22 = 1 - 2 * (qx * qx + qy * qy)
    # air-relative velocity in the body frame
    dvx, dvy, dvz = s[3] - v_air[0], s[4] - v_air[1], s[5] - v_air[2]
    ubx = r00 * dvx + r10 * dvy + r20 * dvz
    uby = r01 * dvx + r11 * dvy + r21 * dvz
    n = rotors.shape[0]
    fz = 0.0
    fx = 0.0
    fy = 0.0
    tx = 0.0
    ty = 0.0
    tz = 0.0
    ds = np.zeros(s.shape[0])
    for i in range(n):
        om = s[13 + i]
        thrust = b * om * om
        dragx = -cd * abs(om) * ubx
        dragy = -cd * abs(om) * uby
        x, y, d = rotors[i, 0], rotors[i, 1], rotors[i, 2]
        fz += thrust
        fx += dragx
        fy += dragy
        tx += y * thrust
        ty += -x * thrust
        tz += x * dragy - y * dragx - d * km * thrust
        cmd = min(max(w_cmd[i], 0.0), w_max)
        tau = tau_up if cmd > om else tau_down
        ds[13 + i] = (cmd - om) / tau
    ds[0], ds[1], ds[2] = s[3], s[4], s[5]
    ds[3] = (r00 * fx + r01 * fy + r02 * fz + f_wind[0]) / m
    ds[4] = (r10 * fx + r11 * fy + r12 * fz + f_wind[1]) / m
    ds[5] = (r20 * fx + r21 * fy + r22 * fz + f_wind[2]) / m - g
    # q̇ = ½ q ⊗ [ω, 0]
    ds[6] = 0.5 * (qw * wx + qy * wz - qz * wy)
    ds[7] = 0.5 * (qw * wy - qx * wz + qz * wx)
    ds[8] = 0.5 * (qw * wz + qx * wy - qy * wx)
    ds[9] = 0.5 * (-qx * wx - qy * wy - qz * wz)
    # J ω̇ = τ − ω × J ω
    ds[10] = (tx - (wy * jz * wz - wz * jy * wy)) / jx
    ds[11] = (ty - (wz * jx * wx - wx * jz * wz)) / jy
    ds[12] = (tz - (wx * jy * wy - wy * jx * wx)) / jz
    return ds


@njit(cache=True)
def integrate(
    s: FloatArray,
    w_cmd: FloatArray,
    f_wind: FloatArray,
    v_air: FloatArray,
    dt_s: float,
    steps: int,
    c: FloatArray,
    rotors: FloatArray,
) -> FloatArray:  # pragma: no cover - compiled
    """``steps`` RK4 steps of ``dt_s`` with constant commands and wind; returns the new state."""
    x = s.copy()
    for _ in range(steps):
        k1 = _deriv(x, w_cmd, f_wind, v_air, c, rotors)
        k2 = _deriv(x + 0.5 * dt_s * k1, w_cmd, f_wind, v_air, c, rotors)
        k3 = _deriv(x + 0.5 * dt_s * k2, w_cmd, f_wind, v_air, c, rotors)
        k4 = _deriv(x + dt_s * k3, w_cmd, f_wind, v_air, c, rotors)
        x = x + dt_s / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        nq = np.sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9])
        x[6:10] = x[6:10] / nq
    return x
