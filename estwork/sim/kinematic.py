"""A small, exactly known flight for examples, tests and benchmarks.

The body flies a horizontal circle (radius 1 m, 0.5 rad/s) with a slow altitude
wave while yawing at a constant rate; the IMU (body = IMU frame) measures
specific force and rate with constant biases and white noise, and reports its
attitude.  Each IMU sample is the exact mean over the interval it closes
(velocity increment over the step, constant rate), so a filter that holds the
sample over its step integrates it without discretisation error;
a pose sensor mounted at ``p_bs``/``q_bs`` is sampled at ``pose_rate_hz`` and
delivered ``pose_delay_s`` after capture.  Truth holds the body state and the
biases.  This is kinematics, not the Firefly simulator, but its sensor values
(biases, noise, lever arm, delay) default to the simulator's
(:class:`~estwork.sim.params.ImuParams`, :class:`~estwork.sim.params.PoseSensorParams`);
only the rates (200 Hz and 20 Hz) and the unrotated mount are its own.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from estwork.conventions import (
    GRAVITY_MPS2,
    canonical_quat_batch,
    quat_exp_batch,
    quat_multiply_batch,
    rotate_batch,
)
from estwork.io.log import Log, PoseStream, generated_meta
from estwork.io.schema import imu_frame, make_frame, pose_frame, truth_frame
from estwork.sim.params import ImuParams, PoseSensorParams
from estwork.sim.sensors import pose_samples, sensor_rotation

__all__ = ["SyntheticSpec", "pose_stream_from_truth", "poses_from_truth", "synthetic_log"]

_IMU = ImuParams()
_POSE = PoseSensorParams()


@dataclass(frozen=True, slots=True)
class SyntheticSpec:
    """Parameters of :func:`synthetic_log` (SI units).

    The sensor values default to the simulator's (:class:`~estwork.sim.params.ImuParams`
    offsets and white noise, :class:`~estwork.sim.params.PoseSensorParams` noise, lever
    arm and delay); the biases here are constant (no drift).
    """

    duration_s: float = 20.0
    imu_rate_hz: float = 200.0
    pose_rate_hz: float = 20.0
    pose_delay_s: float = _POSE.delay_s
    radius_m: float = 1.0
    omega_radps: float = 0.5
    yaw_rate_radps: float = 0.2
    accel_bias_mps2: tuple[float, float, float] = _IMU.accel_offset_mps2
    gyro_bias_radps: tuple[float, float, float] = _IMU.gyro_offset_radps
    accel_noise_std_mps2: float = _IMU.accel_noise_std_mps2
    gyro_noise_std_radps: float = _IMU.gyro_noise_std_radps
    pose_noise_std_m: float = _POSE.position_std_m
    pose_noise_std_rad: float = _POSE.orientation_std_rad
    p_bs_m: tuple[float, float, float] = _POSE.p_bs_m
    q_bs: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    """The kinematic flight's pose sensor is mounted unrotated (the simulator's is not)."""
    t0_ns: int = 1_700_000_000_000_000_000


def _body(spec: SyntheticSpec, t_s: np.ndarray) -> dict[str, np.ndarray]:
    r, w = spec.radius_m, spec.omega_radps
    wz = 0.3
    c, s = np.cos(w * t_s), np.sin(w * t_s)
    p = np.column_stack([r * c, r * s, 1.0 + 0.2 * np.sin(wz * t_s)])
    v = np.column_stack([-r * w * s, r * w * c, 0.2 * wz * np.cos(wz * t_s)])
    a = np.column_stack([-r * w**2 * c, -r * w**2 * s, -0.2 * wz**2 * np.sin(wz * t_s)])
    yaw = w * t_s + np.pi / 2
    q = canonical_quat_batch(
        np.column_stack([np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2), np.cos(yaw / 2)])
    )
    omega = np.tile([0.0, 0.0, w], (len(t_s), 1))
    return {"p": p, "v": v, "a": a, "q": q, "w": omega}


def synthetic_log(spec: SyntheticSpec | None = None, *, seed: int = 0) -> Log:
    """Generate the flight.

    Args:
        spec: Parameters (defaults when None).
        seed: Seed of the noise generator; the same seed gives the same Log.

    Returns:
        A Log with ``imu`` (with orientation), ``pose`` (sensor frame, delayed) and
        ``truth`` (body state, rates and biases).
    """
    spec = spec or SyntheticSpec()
    rng = np.random.default_rng(seed)
    n_imu = round(spec.duration_s * spec.imu_rate_hz)
    n_pose = round(spec.duration_s * spec.pose_rate_hz)
    t_imu = spec.t0_ns + np.round(np.arange(n_imu) * 1e9 / spec.imu_rate_hz).astype(np.int64)
    t_pose = spec.t0_ns + np.round(np.arange(n_pose) * 1e9 / spec.pose_rate_hz).astype(np.int64)
    body = _body(spec, (t_imu - spec.t0_ns) * 1e-9)
    b_a, b_g = np.asarray(spec.accel_bias_mps2), np.asarray(spec.gyro_bias_radps)
    # f_b = R_wbᵀ (ā_w − g_w), g_w = [0, 0, −g], with ā_w the mean acceleration of the step
    # that the sample closes: (v(t_k) − v(t_k − dt)) / dt
    dt_s = 1.0 / spec.imu_rate_hz
    before = _body(spec, (t_imu - spec.t0_ns) * 1e-9 - dt_s)
    a_mean = (body["v"] - before["v"]) / dt_s
    f_b = rotate_batch(body["q"], a_mean + np.array([0.0, 0.0, GRAVITY_MPS2]), inverse=True)
    f_meas = f_b + b_a + rng.normal(0.0, spec.accel_noise_std_mps2, f_b.shape)
    w_meas = body["w"] + b_g + rng.normal(0.0, spec.gyro_noise_std_radps, body["w"].shape)
    imu = imu_frame(t_imu, t_imu, w_meas, f_meas, body["q"])

    pb = _body(spec, (t_pose - spec.t0_ns) * 1e-9)
    p_bs, q_bs = np.asarray(spec.p_bs_m), np.asarray(spec.q_bs)
    p_ws = pb["p"] + rotate_batch(pb["q"], np.tile(p_bs, (n_pose, 1)))  # p_ws = p_wb + R_wb p_bs
    q_ws = quat_multiply_batch(pb["q"], np.tile(q_bs, (n_pose, 1)))  # q_ws = q_wb ⊗ q_bs
    p_meas = p_ws + rng.normal(0.0, spec.pose_noise_std_m, p_ws.shape)
    dtheta = rng.normal(0.0, spec.pose_noise_std_rad, (n_pose, 3))
    q_meas = quat_multiply_batch(q_ws, quat_exp_batch(dtheta))
    delay_ns = round(spec.pose_delay_s * 1e9)
    pose = pose_frame(t_pose, t_pose + delay_ns, p_meas, q_meas)
    truth = truth_frame(
        t_imu,
        body["p"],
        body["v"],
        body["q"],
        omega_b=body["w"],
        b_a=np.tile(b_a, (n_imu, 1)),
        b_g=np.tile(b_g, (n_imu, 1)),
    )
    meta = generated_meta(
        "synthetic",
        "synthetic",
        frame_ids={
            "imu": "imu",
            "pose": "world",
            "world": "world",
            "truth": "world",
            "truth_child": "body",
        },
        p_bs=(float(p_bs[0]), float(p_bs[1]), float(p_bs[2])),
        q_bs=(float(q_bs[0]), float(q_bs[1]), float(q_bs[2]), float(q_bs[3])),
    )
    return Log(imu, pose, truth, meta)


def poses_from_truth(
    truth: pd.DataFrame,
    *,
    rate_hz: float = _POSE.rate_hz,
    position_std_m: float = _POSE.position_std_m,
    orientation_std_rad: float = _POSE.orientation_std_rad,
    delay_s: float = _POSE.delay_s,
    seed: int = 0,
) -> pd.DataFrame:
    """A pose stream sampled from a truth trajectory, with noise and a delivery delay.

    Args:
        truth: Truth frame (body pose in the world).
        rate_hz: Sampling rate [Hz]; the truth stamp nearest each tick is used.
        position_std_m: White position noise per axis [m].
        orientation_std_rad: White attitude noise per axis (body frame) [rad].
        delay_s: Arrival minus stamp [s].
        seed: Noise seed.

    Returns:
        A pose frame (sensor = body) indexed by the chosen truth stamps.
    """
    rng = np.random.default_rng(seed)
    t = truth.index.to_numpy()
    ticks = np.arange(t[0], t[-1], round(1e9 / rate_hz), dtype=np.int64)
    k = np.unique(np.clip(np.searchsorted(t, ticks), 0, len(t) - 1))
    p = truth[["px", "py", "pz"]].to_numpy()[k] + rng.normal(0.0, position_std_m, (len(k), 3))
    q = quat_multiply_batch(
        truth[["qx", "qy", "qz", "qw"]].to_numpy()[k],
        quat_exp_batch(rng.normal(0.0, orientation_std_rad, (len(k), 3))),
    )
    cols = {
        "t_recv_ns": t[k] + round(delay_s * 1e9),
        "px": p[:, 0],
        "py": p[:, 1],
        "pz": p[:, 2],
        "qx": q[:, 0],
        "qy": q[:, 1],
        "qz": q[:, 2],
        "qw": q[:, 3],
    }
    return make_frame(t[k], cols)


def pose_stream_from_truth(truth: pd.DataFrame, sensor: PoseSensorParams, *, seed: int = 0) -> PoseStream:
    """A further pose sensor of a flight (``Log.extra_poses``), sampled from its truth.

    The sensor sits at ``sensor.p_bs_m`` / ``rpy_bs_rad`` on the body, is sampled at
    ``rate_hz`` (the truth stamp nearest each tick), gets white noise of its σ, and is
    delivered ``delay_s`` after capture; ``position_only`` drops the orientation.

    Args:
        truth: Truth frame (body pose in the world), index ``t_ns``.
        sensor: The sensor (its ``topic`` names the stream).
        seed: Noise seed.

    Returns:
        The stream, with the sensor's extrinsics.
    """
    rng = np.random.default_rng(seed)
    t = truth.index.to_numpy()
    ticks = np.arange(t[0], t[-1], round(1e9 / sensor.rate_hz), dtype=np.int64)
    k = np.unique(np.clip(np.searchsorted(t, ticks), 0, len(t) - 1))
    p_ws, q_ws = pose_samples(
        sensor, truth[["px", "py", "pz"]].to_numpy()[k], truth[["qx", "qy", "qz", "qw"]].to_numpy()[k], rng
    )
    frame = pose_frame(t[k], t[k] + round(sensor.delay_s * 1e9), p_ws, None if sensor.position_only else q_ws)
    q_bs = sensor_rotation(sensor)
    return PoseStream(
        sensor.topic,
        frame,
        "geometry_msgs/msg/PointStamped" if sensor.position_only else "geometry_msgs/msg/PoseStamped",
        (float(sensor.p_bs_m[0]), float(sensor.p_bs_m[1]), float(sensor.p_bs_m[2])),
        (float(q_bs[0]), float(q_bs[1]), float(q_bs[2]), float(q_bs[3])),
    )
