"""Closed-loop flights as in the contest: the controller flies on what the vehicle measures.

Each IMU period (100 Hz) the simulator advances the true state, the IMU sample closing the
period is formed from it (the same hector model and the same seeded draws as
:func:`estwork.sim.sensors.imu_samples`, so the flight's recorded log is exactly what the loop
saw), the poses captured at 10 Hz are delivered ``pose.delay_s`` later, and then:

- the attitude loop reads the IMU's orientation output and gyro through
  :class:`~estwork.control.imu_attitude.ImuAttitude`, the position loop its inputs through
  :class:`~estwork.control.input_filter.PositionInputFilter`;
- the position loop reads an :class:`OnlineEstimator` fed with every IMU sample and every
  pose on its arrival, or the true position and velocity when no estimator is given
  (``on truth``).  It reads the estimate right after the IMU sample, before the poses arriving
  at the same stamp are pushed: the order and the online estimate of
  :func:`estwork.replay.replay` (IMU before measurement on ties), so that the estimates the
  controller flew on equal a replay of the flight's log.

The command computed after sample ``k`` drives the rotors over ``[t_k, t_{k+1})``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import pandas as pd

from estwork.control import Reference, VehicleState, make_controller
from estwork.control.gain_files import ControlGains
from estwork.control.imu_attitude import ImuAttitude
from estwork.control.input_filter import PositionInputFilter
from estwork.control.scores import WINDOW_START_S, ContestScores, contest_scores
from estwork.conventions import (
    gravity_w,
    quat_exp_single,
    quat_multiply_single,
    quat_to_rotmat_single,
)
from estwork.errors import EstworkError
from estwork.filters.base import Estimate, ImuSample, Measurement
from estwork.sim.dynamics import Firefly, integrate
from estwork.sim.imu_synthesis import imu_sample_into
from estwork.sim.params import ScenarioParams, ticks_per_sample
from estwork.sim.reference import reference_at, reference_table
from estwork.sim.sensors import hector_drift, sensor_rotation
from estwork.sim.simulate import SimResult, _outputs
from estwork.sim.wind import Wind
from estwork.typing import FloatArray
from estwork.vehicle import hover_rotor_speed

__all__ = [
    "ROTOR_LIMIT_FRACTION",
    "ClosedLoopResult",
    "LimitTimes",
    "OnlineEstimator",
    "StopCheck",
    "disturbance_onset_s",
    "fly",
    "limit_times",
]

ROTOR_LIMIT_FRACTION = 0.999
"""A rotor at this fraction of ``max_rotor_speed_radps`` or faster counts as at its limit."""

StopCheck = Callable[[float, FloatArray, FloatArray], str | None]
"""``(t_s, state, p_ref_w) -> cause or None``: called after each IMU period on the true state
(``p v q ω`` then the rotor speeds, shape (13 + rotors,)) and the reference position [m]."""


class OnlineEstimator(Protocol):
    """A state estimator stepped by the flight: the replay stepper's interface.

    ``estimate().x`` starts with ``p_wb(3), v_wb(3)`` (every built-in filter's layout).
    """

    def push_imu(self, sample: ImuSample) -> None: ...

    def push_measurement(self, z: Measurement) -> None: ...

    def estimate(self) -> Estimate: ...


@dataclass(frozen=True, slots=True)
class LimitTimes:
    """How long a flight spent at its actuator limits (IMU periods at the limit × period).

    Attributes:
        tilt_s: Time the commanded roll or pitch was at ``controller.max_tilt_rad`` [s].
        tilt_from_s: First time it was [s] (None when never).
        rotor_speed_s: Time a rotor ran at its speed limit (:data:`ROTOR_LIMIT_FRACTION`) [s].
        rotor_speed_from_s: First time one did [s] (None when never).
        max_tilt_rad: The tilt limit [rad].
    """

    tilt_s: float = 0.0
    tilt_from_s: float | None = None
    rotor_speed_s: float = 0.0
    rotor_speed_from_s: float | None = None
    max_tilt_rad: float = 0.5

    def as_dict(self) -> dict[str, float | None]:
        """The ``metrics.json`` keys: ``tilt_limit_s``, ``rotor_speed_limit_s`` and when each began."""
        return {
            "tilt_limit_s": self.tilt_s,
            "tilt_limit_from_s": self.tilt_from_s,
            "rotor_speed_limit_s": self.rotor_speed_s,
            "rotor_speed_limit_from_s": self.rotor_speed_from_s,
        }


def limit_times(
    t_s: FloatArray,
    tilt_cmd_rad: FloatArray,
    rotor_speeds_radps: FloatArray,
    max_tilt_rad: float,
    max_rotor_speed_radps: float,
) -> LimitTimes:
    """The time a flight spent at the tilt limit and at the rotor-speed limit.

    Args:
        t_s: Sample times from the start [s], shape (N,), evenly spaced.
        tilt_cmd_rad: Commanded roll and pitch [rad], shape (N, 2) (NaN where there is none).
        rotor_speeds_radps: Rotor speeds [rad/s], shape (N, rotors).
        max_tilt_rad: The controller's tilt limit [rad].
        max_rotor_speed_radps: The rotors' speed limit [rad/s].

    Returns:
        Each time as the number of samples at the limit times the sample period.
    """
    dt_s = float(t_s[1] - t_s[0]) if len(t_s) > 1 else 0.0
    with np.errstate(invalid="ignore"):
        tilted = np.max(np.abs(np.nan_to_num(tilt_cmd_rad)), axis=1) >= max_tilt_rad * (1.0 - 1e-9)
    saturated = np.max(rotor_speeds_radps, axis=1) >= ROTOR_LIMIT_FRACTION * max_rotor_speed_radps

    def first(mask: FloatArray) -> float | None:
        hits = np.flatnonzero(mask)
        return float(t_s[hits[0]]) if len(hits) else None

    return LimitTimes(
        float(np.count_nonzero(tilted)) * dt_s,
        first(tilted),
        float(np.count_nonzero(saturated)) * dt_s,
        first(saturated),
        max_tilt_rad,
    )


@dataclass(frozen=True)
class ClosedLoopResult:
    """A closed-loop flight.

    Attributes:
        sim: The true flight and its sensor log (the IMU and poses the loop consumed).
        estimates: Online estimate after each IMU sample: index IMU ``t_ns``, columns
            ``px py pz vx vy vz``; None on truth.
        attitude: What the attitude loop read after each IMU sample: index ``t_ns``, columns
            ``qx qy qz qw wx wy wz``.
        scores: The contest scores of the true flight (DESIGN §7); None when a stopped
            flight ends before the RMS window.
        stopped: Why the flight stopped early (``"at 12.34 s: …"``), None when it flew to the end.
        limits: How long the flight spent at the tilt and rotor-speed limits.
    """

    sim: SimResult
    estimates: pd.DataFrame | None
    attitude: pd.DataFrame
    scores: ContestScores | None
    stopped: str | None = None
    limits: LimitTimes = LimitTimes()


def disturbance_onset_s(sc: ScenarioParams) -> float | None:
    """When the scenario's wind starts [s] (None in still air)."""
    return Wind(sc.wind).disturbance_start_s


class _ImuErrors:
    """The IMU's offsets, drifts and noise for a whole flight, drawn as ``imu_samples`` draws them."""

    def __init__(self, sc: ScenarioParams, n: int, dt_s: float, rng: np.random.Generator) -> None:
        p = sc.imu
        self.b_a = np.asarray(p.accel_offset_mps2) + hector_drift(
            n, dt_s, p.accel_drift_mps2, p.accel_drift_frequency_hz, rng
        )
        self.b_g = np.asarray(p.gyro_offset_radps) + hector_drift(
            n, dt_s, p.gyro_drift_radps, p.gyro_drift_frequency_hz, rng
        )
        self.n_a = rng.normal(0.0, p.accel_noise_std_mps2, (n, 3))
        self.n_g = rng.normal(0.0, p.gyro_noise_std_radps, (n, 3))


def _imu_sample(
    s_prev: FloatArray, s: FloatArray, j: int, err: _ImuErrors, dt_s: float, g_w: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Measured ``(ω_b, f_b, q_ahrs)`` of the period from ``s_prev`` to ``s`` (error row ``j``).

    ``f_b = Rᵀ (Δv/dt − g)`` and ``ω_b = Log(q_{k−1}⁻¹ q_k) / dt`` plus the errors, and the
    attitude tilted by the accelerometer error (:func:`estwork.sim.imu_synthesis.imu_sample_into`).
    """
    w_meas, f_meas, q_ahrs = np.empty(3), np.empty(3), np.empty(4)
    imu_sample_into(
        s_prev, s, err.b_a[j], err.n_a[j], err.b_g[j], err.n_g[j], dt_s, g_w, w_meas, f_meas, q_ahrs
    )
    return w_meas, f_meas, q_ahrs


def fly(
    sc: ScenarioParams,
    gains: ControlGains | None = None,
    *,
    estimator: OnlineEstimator | None = None,
    window_start_s: float = WINDOW_START_S,
    tick: Callable[[int], None] | None = None,
    stop: StopCheck | None = None,
) -> ClosedLoopResult:
    """Fly ``sc`` in closed loop: attitude on the IMU, position on ``estimator`` (or on truth).

    Args:
        sc: Scenario (its ``controller`` table is ignored when ``gains`` is given).
        gains: Controller gains and the attitude loop's IMU prefilter (default: the
            scenario's controller on the raw IMU).
        estimator: Online position/velocity estimator; None flies the position loop on truth.
        window_start_s: Start of the scores' RMS window [s] (DESIGN §7: 10 s).
        tick: Progress callback (IMU periods done).
        stop: Divergence check; a cause it returns ends the flight there, keeping what was
            flown.  An estimator error (:class:`~estwork.errors.EstworkError`, e.g. a filter
            health check) also ends the flight, with its message as the cause.

    Returns:
        The flight, its sensor log, the estimates and the scores.  A stopped flight's
        ``sim.flight``, estimates and ``sim.log`` end at the stop; the log holds the samples
        the loop saw (their noise drawn for the whole flight, as in the loop).

    Raises:
        ValueError: ``gains.controller.rate_hz`` is above the IMU rate or does not divide it.
    """
    gains = gains or ControlGains(controller=sc.controller)
    vp = sc.vehicle
    ff = Firefly(vp)
    consts, rotors = ff.constants, ff.rotors
    n_rot = len(vp.rotor_angles_deg)
    ctrl = make_controller(gains.controller, vp)
    ctrl.reset()
    att = ImuAttitude(gains.imu_attitude)
    smooth = PositionInputFilter(gains.position_input)
    wind = Wind(sc.wind)
    imu_hz = sc.imu.rate_hz
    dt = 1.0 / imu_hz
    dt_ns = round(dt * 1e9)
    phys_per_tick = round(sc.physics_rate_hz / imu_hz)
    ticks_per_ctrl = ticks_per_sample("controller.rate_hz", gains.controller.rate_hz, imu_hz)
    ticks_per_pose = ticks_per_sample("pose.rate_hz", sc.pose.rate_hz, imu_hz)
    delay_ns = round(sc.pose.delay_s * 1e9)  # as the log records it
    n = round(sc.duration_s * imu_hz)
    g_w = gravity_w(vp.gravity_mps2)
    imu_rng, pose_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(sc.seed).spawn(2))
    err = _ImuErrors(sc, n, dt, imu_rng)
    n_pose = len(range(ticks_per_pose, n + 1, ticks_per_pose))
    pose_dp = pose_rng.normal(0.0, sc.pose.position_std_m, (n_pose, 3))  # as pose_samples draws
    pose_dth = pose_rng.normal(0.0, sc.pose.orientation_std_rad, (n_pose, 3))
    p_bs = np.asarray(sc.pose.p_bs_m, dtype=np.float64)
    q_bs = sensor_rotation(sc.pose)

    s = np.zeros(13 + n_rot)
    s[0:3] = sc.initial_position_m
    s[9] = 1.0
    s[13:] = hover_rotor_speed(vp)
    states = np.empty((n + 1, 13 + n_rot))
    states[0] = s
    ref_p = np.empty((n + 1, 3))
    cmds = np.full((n + 1, 4), np.nan)
    est_pv = np.full((n + 1, 6), np.nan)
    att_log = np.full((n + 1, 7), np.nan)
    w_cmd = s[13:].copy()
    pending: list[Measurement] = []
    stopped: str | None = None
    n_flown = n
    t_tab = np.arange(n + 1, dtype=np.float64) * dt
    ref_tab = reference_table(sc.reference, t_tab)
    yaw_ref = sc.reference.yaw_rad
    winds = wind.force_table_w(t_tab)
    v_air = np.asarray(wind.air_velocity_w(0.0), dtype=np.float64)
    dt_phys = dt / phys_per_tick
    for k in range(n + 1):
        t = k * dt
        t_ns = sc.start_time_ns + k * dt_ns
        ref = Reference(ref_tab[0][k], ref_tab[1][k], ref_tab[2][k], yaw_ref)
        ref_p[k] = ref.p_w
        if k > 0:
            w_m, f_m, q_ahrs = _imu_sample(states[k - 1], s, k - 1, err, dt, g_w)
            att.update(w_m, q_ahrs, dt)
            att_log[k, :4], att_log[k, 4:] = att.q_wb, att.omega_b
            if k % ticks_per_pose == 0:  # a pose captured now, delivered delay_s later
                j = k // ticks_per_pose - 1
                q_ws = quat_multiply_single(quat_multiply_single(s[6:10], q_bs), quat_exp_single(pose_dth[j]))
                p_ws = s[0:3] + quat_to_rotmat_single(s[6:10]) @ p_bs + pose_dp[j]
                pending.append(Measurement(t_ns, t_ns + delay_ns, p_ws, q_ws))
            if estimator is not None:
                try:
                    # arrivals since the last tick, before this one's IMU sample (replay's order)
                    while pending and pending[0].t_recv_ns < t_ns:
                        estimator.push_measurement(pending.pop(0))
                    estimator.push_imu(ImuSample(t_ns, w_m, f_m, q_ahrs))
                except EstworkError as exc:
                    stopped, n_flown = f"at {t:.2f} s: estimator: {exc}", k - 1
                    break
                est_pv[k] = estimator.estimate().x[:6]  # replay's online estimate at this IMU stamp
            if k % ticks_per_ctrl == 0:
                p_c, v_c = (
                    (s[0:3].copy(), s[3:6].copy()) if estimator is None else (est_pv[k, :3], est_pv[k, 3:])
                )
                p_c, v_c = smooth.update(p_c, v_c, dt * ticks_per_ctrl)
                last = ctrl.command(VehicleState(p_c, v_c, att.q_wb, att.omega_b), ref, dt * ticks_per_ctrl)
                w_cmd = np.asarray(last.rotor_speeds_radps, dtype=np.float64)
                cmds[k] = (last.thrust_n, last.roll_rad, last.pitch_rad, last.yaw_rate_radps)
            else:
                cmds[k] = cmds[k - 1]
            try:
                # arrivals at t_k: after the IMU (replay's order)
                while estimator is not None and pending and pending[0].t_recv_ns <= t_ns:
                    estimator.push_measurement(pending.pop(0))
            except EstworkError as exc:
                stopped, n_flown = f"at {t:.2f} s: estimator: {exc}", k
                break
        if k == n:
            break
        s = integrate(s, w_cmd, winds[k], v_air, dt_phys, phys_per_tick, consts, rotors)
        states[k + 1] = s
        if tick is not None and k % 500 == 499:
            tick(500)
        if stop is not None:
            cause = stop((k + 1) * dt, s, ref_tab[0][k + 1])
            if cause is not None:
                stopped, n_flown = f"at {(k + 1) * dt:.2f} s: {cause}", k + 1
                break
    if stopped is not None:
        m = n_flown + 1
        states, ref_p, winds, cmds, est_pv, att_log = (
            a[:m] for a in (states, ref_p, winds, cmds, est_pv, att_log)
        )
        ref_p[-1] = reference_at(sc.reference, n_flown * dt).p_w
        winds[-1] = wind.force_w(n_flown * dt)
    sim = _outputs(sc, states, ref_p, winds, cmds, dt, ticks_per_pose, g_w, n_full=n)
    f = sim.flight
    index = f.index
    window_ok = len(index) and (index[-1] - index[0]) * 1e-9 >= window_start_s
    scores = (
        contest_scores(
            index.to_numpy(),
            f[["px", "py", "pz"]].to_numpy(),
            f[["ref_px", "ref_py", "ref_pz"]].to_numpy(),
            f[["wx", "wy", "wz"]].to_numpy(),
            window_start_s=window_start_s,
            disturbance_onset_s=disturbance_onset_s(sc),
        )
        if stopped is None or window_ok
        else None
    )
    attitude = pd.DataFrame(att_log[1:], index=index[1:], columns=["qx", "qy", "qz", "qw", "wx", "wy", "wz"])
    estimates = (
        None
        if estimator is None
        else pd.DataFrame(est_pv[1:], index=index[1:], columns=["px", "py", "pz", "vx", "vy", "vz"])
    )
    limits = limit_times(
        (index.to_numpy() - index[0]) * 1e-9,
        f[["roll_cmd", "pitch_cmd"]].to_numpy(),
        states[:, 13:],
        gains.controller.max_tilt_rad,
        vp.max_rotor_speed_radps,
    )
    return ClosedLoopResult(sim, estimates, attitude, scores, stopped, limits)
