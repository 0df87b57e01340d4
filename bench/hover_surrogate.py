"""A linearised hover model of the closed loop, vectorised over many gain sets (search surrogate).

Per horizontal axis (x by pitch with J_y, y by roll with J_x) and for z, around hover:

    ẍ = g θ + d_x − k_drag ẋ            (tilt gives g θ; rotor drag ``c_d Σ|ω_i|/m`` damps)
    θ̈ = α,  α̇ = (α_cmd − α)/τ_motor     (the rotors' first-order lag on the torque)
    α_cmd = −(K_R/J)(θ − θ_d) − (K_ω/J) θ̇,  θ_d = u_x / g
    z̈ = a_z + d_z,  ȧ_z = (u_z − a_z)/τ_motor

with ``u`` the seed's backstepping law (``estwork.control.backstepping``) held over the 10 ms
control period, integrated at 1 ms from the disturbance onset for ``horizon_s``.  The flight is
noise-free, so the hover floor of the angular-velocity RMS (the IMU noise through the attitude
loop, measured on the full simulator) is added in quadrature.  Scores follow DESIGN §7 with the
task's window (10 s to the end) and the 0.05 m band.
"""

from __future__ import annotations

import numpy as np
from estwork.sim.vehicle import hover_rotor_speed

from estwork.sim.params import ScenarioParams, VehicleParams
from estwork.sim.wind import Wind


def surrogate_scores(
    sc: ScenarioParams,
    gains: np.ndarray,
    *,
    z_gains: tuple[float, float, float] = (3.0, 3.0, 2.0),
    hover_floor_radps: float = 0.0045,
    horizon_s: float = 30.0,
) -> dict[str, np.ndarray]:
    """Scores of ``B`` gain sets on the linear model of scenario ``sc``'s disturbance.

    Args:
        sc: Scenario (vehicle, wind onset and force, duration).
        gains: ``[c, c_dot, λ, K_R, K_ω]`` per row (x/y shared), shape (B, 5).
        z_gains: Altitude ``(c_z, c_ż, λ_z)``.
        hover_floor_radps: Angular-velocity RMS of the undisturbed hover, added in quadrature.
        horizon_s: Simulated time after the onset [s].

    Returns:
        ``position_rms_m``, ``angular_velocity_rms_radps``, ``settling_time_s``, each shape (B,).
    """
    vp: VehicleParams = sc.vehicle
    wind = Wind(sc.wind)
    onset = wind.disturbance_start_s or 0.0
    g = vp.gravity_mps2
    m = vp.mass_kg
    k_drag = vp.rotor_drag_coefficient * len(vp.rotor_angles_deg) * hover_rotor_speed(vp) / m
    tau = 0.5 * (vp.motor_time_constant_up_s + vp.motor_time_constant_down_s)
    j_axes = np.array([vp.inertia_kgm2[1], vp.inertia_kgm2[0]])  # x moves by pitch, y by roll
    b = len(gains)
    c, cd, lam, kr, kw = (gains[:, i][:, None] for i in range(5))  # (B, 1) against the 2 axes
    kr_j, kw_j = kr / j_axes, kw / j_axes
    cz, czd, lz = z_gains
    dt, n_sub = 1e-3, 10
    n = round(horizon_s / dt)
    x = np.zeros((b, 2))
    v = np.zeros((b, 2))
    th = np.zeros((b, 2))
    om = np.zeros((b, 2))
    al = np.zeros((b, 2))
    chi = np.zeros((b, 2))
    z = np.zeros(b)
    vz = np.zeros(b)
    az = np.zeros(b)
    chiz = np.zeros(b)
    uz = np.zeros(b)
    th_d = np.zeros((b, 2))
    e2 = np.zeros(b)
    w2 = np.zeros(b)
    last_out = np.full(b, -1.0)
    for k in range(n):
        t = onset + k * dt
        f_w = wind.force_w(t) / m
        d = f_w[:2]
        if k % n_sub == 0:
            ex, ez = -x, -z
            chi += ex * (dt * n_sub)
            chiz += ez * (dt * n_sub)
            edot = c * ex + lam * chi - v
            u = (1 - c * c + lam) * ex + (c + cd) * edot - c * lam * chi
            th_d = np.clip(u / g, -0.5, 0.5)
            ezdot = cz * ez + lz * chiz - vz
            uz = (1 - cz * cz + lz) * ez + (cz + czd) * ezdot - cz * lz * chiz
        a_cmd = -kr_j * (th - th_d) - kw_j * om
        # explicit Euler at 1 ms (the fastest pole, the motor, is at 1/τ ≈ 50/s)
        x, v = x + dt * v, v + dt * (g * th + d - k_drag * v)
        th, om, al = th + dt * om, om + dt * al, al + dt * (a_cmd - al) / tau
        z, vz, az = z + dt * vz, vz + dt * (az + f_w[2]), az + dt * (uz - az) / tau
        err = np.sqrt(x[:, 0] ** 2 + x[:, 1] ** 2 + z**2)
        e2 += err**2 * dt
        w2 += (om[:, 0] ** 2 + om[:, 1] ** 2) * dt
        last_out = np.where(err >= 0.05, t + dt - onset, last_out)
        if not np.all(np.isfinite(err)):
            err = np.nan_to_num(err, nan=1e9, posinf=1e9)
    window = sc.duration_s - 10.0
    bad = ~np.isfinite(e2) | (err > 0.05)
    settle = np.where(last_out < 0, 0.0, last_out)
    settle = np.where(bad, np.inf, settle)
    pos = np.sqrt(e2 / window)
    omega = np.sqrt(w2 / window + hover_floor_radps**2)
    pos[bad], omega[bad] = np.inf, np.inf
    return {"position_rms_m": pos, "angular_velocity_rms_radps": omega, "settling_time_s": settle}
