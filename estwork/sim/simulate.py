"""Fly a scenario: physics at ``physics_rate_hz``, controller and IMU at their rates, pose sensor.

The controller sees the true state (``estwork simulate``); sensors are sampled from
the true flight afterwards with their own seeded generators, so that the same seed
gives the same log bit for bit.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pandas as pd

from estwork.config import to_mapping
from estwork.control import BacksteppingController, Controller, VehicleState, make_controller
from estwork.conventions import gravity_w
from estwork.io.log import Log, PoseStream, generated_meta, with_pose_streams
from estwork.io.schema import imu_frame, make_frame, pose_frame, truth_frame
from estwork.jit import start_numba
from estwork.sim.dynamics import Firefly, integrate
from estwork.sim.params import ScenarioParams, ticks_per_sample
from estwork.sim.reference import reference_at, reference_table
from estwork.sim.scenario import SCENARIO_META_KEY
from estwork.sim.sensors import imu_samples, pose_samples, sensor_rotation
from estwork.sim.truth_loop import truth_flight
from estwork.sim.wind import Wind
from estwork.vehicle.params import hover_rotor_speed

__all__ = ["SimResult", "simulate"]

_TICK_BLOCK = 500
"""IMU periods between progress callbacks."""


@dataclass(frozen=True)
class SimResult:
    """A simulated flight.

    Attributes:
        log: IMU, delayed pose and truth, ready for replay or writing.
        flight: True flight at the IMU rate: ``t_ns`` index, ``px … qw``, ``wx wy wz``,
            ``ref_px ref_py ref_pz``, rotor speeds ``w1 … w6``, wind force ``fx fy fz``,
            commands ``thrust_n roll_cmd pitch_cmd yaw_rate_cmd``.
        scenario: The parameters flown.
    """

    log: Log
    flight: pd.DataFrame
    scenario: ScenarioParams


def simulate(
    sc: ScenarioParams,
    *,
    controller: Controller | None = None,
    tick: Callable[[int], None] | None = None,
) -> SimResult:
    """Fly ``sc`` with the controller on the true state.

    Args:
        sc: Scenario.
        controller: Overrides the scenario's controller.
        tick: Progress callback (IMU periods done).

    Returns:
        The flight and its sensor log.
    """
    vp = sc.vehicle
    ff = Firefly(vp)
    consts, rotors = ff.constants, ff.rotors
    n_rot = len(vp.rotor_angles_deg)
    ctrl = controller or make_controller(sc.controller, vp)
    ctrl.reset()
    wind = Wind(sc.wind)
    imu_hz = sc.imu.rate_hz
    dt = 1.0 / imu_hz
    phys_per_tick = round(sc.physics_rate_hz / imu_hz)
    ticks_per_ctrl = ticks_per_sample("controller.rate_hz", sc.controller.rate_hz, imu_hz)
    ticks_per_pose = ticks_per_sample("pose.rate_hz", sc.pose.rate_hz, imu_hz)
    n = round(sc.duration_s * imu_hz)
    g_w = gravity_w(vp.gravity_mps2)

    s = np.zeros(13 + n_rot)
    s[0:3] = sc.initial_position_m
    s[9] = 1.0
    s[13:] = hover_rotor_speed(vp)
    states = np.empty((n + 1, 13 + n_rot))
    states[0] = s
    ref_p = np.empty((n + 1, 3))
    winds = np.empty((n + 1, 3))
    cmds = np.full((n + 1, 4), np.nan)
    w_cmd = s[13:].copy()
    if type(ctrl) is BacksteppingController:  # the whole flight compiled
        start_numba()
        t_s = np.arange(n + 1, dtype=np.float64) * dt
        ref_p, ref_v, _ = reference_table(sc.reference, t_s)
        winds = wind.force_table_w(t_s)
        for k0 in range(0, n + 1, _TICK_BLOCK):
            truth_flight(
                states,
                cmds,
                w_cmd,
                k0,
                min(k0 + _TICK_BLOCK, n + 1),
                ticks_per_ctrl,
                phys_per_tick,
                dt,
                ref_p,
                ref_v,
                float(sc.reference.yaw_rad),
                winds,
                np.asarray(wind.air_velocity_w(0.0), dtype=np.float64),
                consts,
                rotors,
                ctrl.chi,
                ctrl.gain_vector,
                ctrl.pinv,
                ctrl.alloc.inertia,
                ctrl.alloc.w_max_sq,
            )
            if tick is not None and k0 + _TICK_BLOCK <= n:
                tick(_TICK_BLOCK)
        return _outputs(sc, states, ref_p, winds, cmds, dt, ticks_per_pose, g_w)
    last = None
    for k in range(n + 1):
        t = k * dt
        ref = reference_at(sc.reference, t)
        ref_p[k] = ref.p_w
        if k % ticks_per_ctrl == 0:
            st = VehicleState(s[0:3].copy(), s[3:6].copy(), s[6:10].copy(), s[10:13].copy())
            last = ctrl.command(st, ref, dt * ticks_per_ctrl)
            w_cmd = np.asarray(last.rotor_speeds_radps, dtype=np.float64)
        assert last is not None
        cmds[k] = (last.thrust_n, last.roll_rad, last.pitch_rad, last.yaw_rate_radps)
        f_w = wind.force_w(t)
        winds[k] = f_w
        if k == n:
            break
        s = integrate(
            s, w_cmd, f_w, wind.air_velocity_w(t), dt / phys_per_tick, phys_per_tick, consts, rotors
        )
        states[k + 1] = s
        if tick is not None and k % _TICK_BLOCK == _TICK_BLOCK - 1:
            tick(_TICK_BLOCK)
    return _outputs(sc, states, ref_p, winds, cmds, dt, ticks_per_pose, g_w)


def _outputs(
    sc: ScenarioParams,
    states: np.ndarray,
    ref_p: np.ndarray,
    winds: np.ndarray,
    cmds: np.ndarray,
    dt: float,
    ticks_per_pose: int,
    g_w: np.ndarray,
    n_full: int | None = None,
) -> SimResult:
    """The flight, its sensor log and truth from the states of ticks 0…N.

    ``n_full``: the ticks of the whole flight when these are its first N (a flight cut short):
    the sensors' noise is drawn for all of them, so the first N samples are those it flew on.
    """
    n = len(states) - 1
    n_all = n if n_full is None else max(n_full, n)
    dt_ns = round(dt * 1e9)
    t_ns = sc.start_time_ns + np.arange(n + 1, dtype=np.int64) * dt_ns
    p, v, q, w = states[:, 0:3], states[:, 3:6], states[:, 6:10], states[:, 10:13]
    q = q * np.where(q[:, 3:4] < 0, -1.0, 1.0)
    imu_rng, pose_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(sc.seed).spawn(2))
    imu = imu_samples(sc.imu, v, q, dt, g_w, imu_rng, n_draw=n_all)
    imu_frame_ = imu_frame(
        t_ns[1:], t_ns[1:], imu["omega_b"], imu["f_b"], imu["q_ahrs"] if sc.imu.orientation_output else None
    )
    k_pose = np.arange(ticks_per_pose, n + 1, ticks_per_pose)
    n_pose = len(range(ticks_per_pose, n_all + 1, ticks_per_pose))
    p_ws, q_ws = pose_samples(sc.pose, p[k_pose], q[k_pose], pose_rng, n_draw=n_pose)
    delay_ns = round(sc.pose.delay_s * 1e9)
    pose_frame_ = pose_frame(t_ns[k_pose], t_ns[k_pose] + delay_ns, p_ws, q_ws)
    truth = truth_frame(
        t_ns[1:], p[1:], v[1:], q[1:], omega_b=w[1:], b_a=imu["accel_bias"], b_g=imu["gyro_bias"]
    )
    q_bs = sensor_rotation(sc.pose)
    p_bs = sc.pose.p_bs_m
    extra = tuple(_extra_pose(sc, i, p, q, t_ns, dt, n_all) for i in range(len(sc.extra_poses)))
    meta = generated_meta(
        f"estwork.sim:{sc.name}",
        "sim",
        frame_ids={
            "imu": "firefly/imu",
            "pose": "world",
            "pose_child": "firefly/pose_sensor",
            "world": "world",
            "truth": "world",
            "truth_child": "firefly/base_link",
        },
        p_bs=(float(p_bs[0]), float(p_bs[1]), float(p_bs[2])),
        q_bs=(float(q_bs[0]), float(q_bs[1]), float(q_bs[2]), float(q_bs[3])),
        extra={"scenario": sc.name, "seed": sc.seed, SCENARIO_META_KEY: to_mapping(sc)},
    )
    flight_cols: dict[str, np.ndarray] = {}
    for name, arr in (("p", p), ("v", v)):
        for i, a in enumerate("xyz"):
            flight_cols[f"{name}{a}"] = arr[:, i]
    for i, c in enumerate(("qx", "qy", "qz", "qw")):
        flight_cols[c] = q[:, i]
    for i, a in enumerate("xyz"):
        flight_cols[f"w{a}"] = w[:, i]
    for i, a in enumerate("xyz"):
        flight_cols[f"ref_p{a}"] = ref_p[:, i]
    for j in range(states.shape[1] - 13):
        flight_cols[f"w{j + 1}"] = states[:, 13 + j]
    for i, a in enumerate("xyz"):
        flight_cols[f"f{a}"] = winds[:, i]
    for j, c in enumerate(("thrust_n", "roll_cmd", "pitch_cmd", "yaw_rate_cmd")):
        flight_cols[c] = cmds[:, j]
    flight = make_frame(t_ns, flight_cols)
    log = Log(imu_frame_, pose_frame_, truth, meta)
    return SimResult(with_pose_streams(log, extra) if extra else log, flight, sc)


def _extra_pose(
    sc: ScenarioParams, i: int, p: np.ndarray, q: np.ndarray, t_ns: np.ndarray, dt: float, n_all: int
) -> PoseStream:
    """The ``i``-th further pose sensor of the scenario, sampled from the true body poses.

    Its noise has a generator of its own (seeded by the scenario's seed and ``i``), so
    adding a sensor leaves the IMU and the first sensor's samples as they were.
    """
    ps = sc.extra_poses[i]
    ticks = max(1, round(1.0 / (dt * ps.rate_hz)))
    k = np.arange(ticks, len(p), ticks)
    rng = np.random.default_rng(np.random.SeedSequence([sc.seed, 1 + i]))
    p_ws, q_ws = pose_samples(ps, p[k], q[k], rng, n_draw=len(range(ticks, n_all + 1, ticks)))
    frame = pose_frame(t_ns[k], t_ns[k] + round(ps.delay_s * 1e9), p_ws, None if ps.position_only else q_ws)
    q_bs = sensor_rotation(ps)
    return PoseStream(
        ps.topic,
        frame,
        "geometry_msgs/msg/PointStamped" if ps.position_only else "geometry_msgs/msg/PoseStamped",
        (float(ps.p_bs_m[0]), float(ps.p_bs_m[1]), float(ps.p_bs_m[2])),
        (float(q_bs[0]), float(q_bs[1]), float(q_bs[2]), float(q_bs[3])),
    )
