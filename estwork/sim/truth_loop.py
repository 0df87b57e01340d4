"""The on-truth flight of :func:`estwork.sim.simulate.simulate` as one compiled loop.

With the scenario's backstepping controller the whole flight (controller, then the physics
over each IMU period) runs in :func:`truth_flight` on tables of the reference and the wind
made beforehand; the numbers are those of the Python loop, bit for bit.
"""

from __future__ import annotations

from numba import njit

from estwork.control.kernels import backstepping_step
from estwork.sim.dynamics import integrate
from estwork.typing import FloatArray

__all__ = ["truth_flight"]


@njit(cache=True)
def truth_flight(
    states: FloatArray,
    cmds: FloatArray,
    w_cmd: FloatArray,
    k_start: int,
    k_stop: int,
    ticks_per_ctrl: int,
    phys_per_tick: int,
    dt_s: float,
    p_ref_w: FloatArray,
    v_ref_w: FloatArray,
    yaw_ref_rad: float,
    f_wind_w: FloatArray,
    v_air_w: FloatArray,
    consts: FloatArray,
    rotors: FloatArray,
    chi: FloatArray,
    gains: FloatArray,
    pinv: FloatArray,
    inertia: FloatArray,
    w_max_sq: float,
) -> None:  # pragma: no cover - compiled
    """IMU periods ``k_start … k_stop − 1`` of a flight on the true state, in place.

    Args:
        states: True states at the IMU ticks, ``p v q ω`` then the rotor speeds, shape
            (N + 1, 13 + n_rotors); row ``k_start`` is read, rows after it written.
        cmds: ``thrust_n roll pitch yaw_rate`` in force at each tick, shape (N + 1, 4).
        w_cmd: Rotor speed command in force [rad/s], shape (n_rotors,); updated in place.
        k_start: First tick to fly.
        k_stop: One past the last tick (at most N + 1; tick N records its command only).
        ticks_per_ctrl: IMU ticks per control period.
        phys_per_tick: Physics steps per IMU tick.
        dt_s: IMU period [s].
        p_ref_w: Reference positions at the ticks [m], shape (N + 1, 3).
        v_ref_w: Reference velocities [m/s], shape (N + 1, 3).
        yaw_ref_rad: Reference yaw [rad].
        f_wind_w: Wind force at the ticks [N], shape (N + 1, 3).
        v_air_w: Air velocity [m/s], shape (3,).
        consts: :attr:`Firefly.constants <estwork.sim.dynamics.Firefly.constants>`.
        rotors: :attr:`Firefly.rotors <estwork.sim.dynamics.Firefly.rotors>`.
        chi: The controller's position error integrals, shape (3,); advanced in place.
        gains: The controller's gain vector (:data:`estwork.control.kernels.GAIN_LAYOUT`).
        pinv: Allocation pseudo-inverse, shape (n_rotors, 4).
        inertia: Diagonal of the inertia [kg m²], shape (3,).
        w_max_sq: Largest ω² [rad²/s²].
    """
    n = states.shape[0] - 1
    s = states[k_start].copy()
    dt_ctrl = dt_s * ticks_per_ctrl
    dt_phys = dt_s / phys_per_tick
    for k in range(k_start, k_stop):
        if k % ticks_per_ctrl == 0:
            thrust, roll, pitch, yaw_rate = backstepping_step(
                s[0:3],
                s[3:6],
                s[6:10],
                s[10:13],
                p_ref_w[k],
                v_ref_w[k],
                yaw_ref_rad,
                dt_ctrl,
                chi,
                gains,
                pinv,
                inertia,
                w_max_sq,
                w_cmd,
            )
            cmds[k, 0], cmds[k, 1], cmds[k, 2], cmds[k, 3] = thrust, roll, pitch, yaw_rate
        else:
            cmds[k] = cmds[k - 1]
        if k == n:
            break
        s = integrate(s, w_cmd, f_wind_w[k], v_air_w, dt_phys, phys_per_tick, consts, rotors)
        states[k + 1] = s
