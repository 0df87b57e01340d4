"""Filter tunings: initial state and covariance, process and measurement noise, gates.

Noise is given as continuous-time densities (``*_density_*_per_rthz``, ``*_rw_*``)
that are discretised with each step's ``dt_s``, or as per-step variances
(``*_step_var_*``) that are used as they are, whichever the file sets; a
per-step variance overrides the density of its block.  Units are in the names.

Per-message variances (``sensor_msgs/Imu`` covariances) convert to densities with the
IMU step: a sample at rate ``1/dt`` whose white noise has per-sample variance σ²
corresponds to a continuous-time density ``σ·sqrt(dt)`` (σ² = density²/dt), e.g.
σ = 0.04 m/s² at 100 Hz is 4e-3 m/s²/√Hz; the filter then discretises the density
with each step's own dt (``Q ≈ density²·dt``), which gives back σ²-sized steps.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from pathlib import Path

from estwork.config import load_config

__all__ = [
    "IMU_ORIENTATIONS",
    "GateTuning",
    "InitialTuning",
    "MeasurementTuning",
    "ProcessTuning",
    "SensorTuning",
    "Tuning",
    "load_tuning",
]


def _positive_or_none(name: str, value: float | None) -> None:
    if value is not None and not (value >= 0 and math.isfinite(value)):
        msg = f"{name} must be a finite number >= 0, got {value}"
        raise ValueError(msg)


def _finite(name: str, values: Iterable[float]) -> None:
    for i, v in enumerate(values):
        if not math.isfinite(v):
            msg = f"{name}[{i}] must be a finite number, got {v}"
            raise ValueError(msg)


@dataclass(frozen=True, slots=True)
class ProcessTuning:
    """Process noise. Densities are continuous-time; step variances are per IMU step."""

    accel_noise_density_mps2_per_rthz: float = 2.0e-3
    gyro_noise_density_radps_per_rthz: float = 1.7e-4
    accel_bias_rw_mps3_per_rthz: float = 3.0e-3
    gyro_bias_rw_radps2_per_rthz: float = 2.0e-5
    lever_arm_rw_m_per_rthz: float = 1.0e-4
    position_step_var_m2: float | None = None
    velocity_step_var_m2ps2: float | None = None
    attitude_step_var_rad2: float | None = None
    accel_bias_step_var_m2ps4: float | None = None
    gyro_bias_step_var_rad2ps2: float | None = None
    lever_arm_step_var_m2: float | None = None

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            _positive_or_none(name, getattr(self, name))


MAX_POSITION_STD_M = 1e6
"""Largest pose position noise [m]: beyond it a measurement carries no information."""
MAX_ORIENTATION_STD_RAD = 10.0
"""Largest pose orientation noise [rad] (π is already no information)."""
MAX_STAMP_JITTER_S = 1.0
"""Largest pose stamp jitter σ [s]."""


@dataclass(frozen=True, slots=True)
class MeasurementTuning:
    """Pose-sensor noise (used when the message carries no covariance, or when told to).

    ``stamp_jitter_s`` is the σ [s] of the error of each pose stamp: a position taken at
    a stamp off by ``δt`` is off by ``v δt``, so every position measurement's variance
    (of every pose sensor) gains ``σ_t² v_i²`` per world axis ``i``, with ``v`` the
    sensor's velocity from its earlier measurements
    (:func:`estwork.replay.inputs.stamp_variances`); 0 turns it off.
    """

    position_std_m: float = 0.01
    orientation_std_rad: float = 0.017
    use_message_covariance: bool = True
    stamp_jitter_s: float = 0.0

    def __post_init__(self) -> None:
        if not (0 <= self.stamp_jitter_s <= MAX_STAMP_JITTER_S):
            top, got = MAX_STAMP_JITTER_S, self.stamp_jitter_s
            msg = f"stamp_jitter_s must be a finite number in [0, {top:g}], got {got}"
            raise ValueError(msg)
        for name, top in (
            ("position_std_m", MAX_POSITION_STD_M),
            ("orientation_std_rad", MAX_ORIENTATION_STD_RAD),
        ):
            value = getattr(self, name)
            if not (0 < value <= top):
                msg = f"{name} must be a finite number in (0, {top:g}], got {value}"
                raise ValueError(msg)


@dataclass(frozen=True, slots=True)
class GateTuning:
    """Chi-square innovation gate and the rule that keeps it from locking the filter out.

    After ``max_rejections`` consecutive rejections, or ``max_gap_s`` without an accepted
    update, the next measurement is admitted unconditionally (and counted as a reset).
    """

    enabled: bool = False
    probability: float = 0.9973
    max_rejections: int = 10
    max_gap_s: float = 1.0

    def __post_init__(self) -> None:
        if not 0 < self.probability < 1:
            msg = f"gate probability must be in (0, 1), got {self.probability}"
            raise ValueError(msg)
        if self.max_rejections < 1 or not (self.max_gap_s > 0 and math.isfinite(self.max_gap_s)):
            msg = (
                f"max_rejections must be >= 1 and max_gap_s a finite number > 0, got "
                f"{self.max_rejections} and {self.max_gap_s}"
            )
            raise ValueError(msg)


@dataclass(frozen=True, slots=True)
class InitialTuning:
    """Initial state (in the filter's ``state_names`` layout) and covariance diagonal.

    Either may be empty: the state then comes from ``--init`` (truth or data) and
    the covariance from the filter's defaults.
    """

    x0: tuple[float, ...] = ()
    p0_var: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        _finite("x0", self.x0)
        for i, v in enumerate(self.p0_var):
            if not (v >= 0 and math.isfinite(v)):
                msg = f"p0_var[{i}] must be a finite number >= 0, got {v}"
                raise ValueError(msg)


@dataclass(frozen=True, slots=True)
class SensorTuning:
    """One pose sensor of a log with several (a ``[[sensors]]`` table of the tuning TOML).

    Unset values fall back: the lever arm and rotation to the log's extrinsic for that
    topic (then zero / identity; for the first sensor, to the top-level ``lever_arm_m``),
    the noise to ``[measurement]``.

    Attributes:
        topic: The sensor's topic or EuRoC stream (as given to ``--pose-topic``).
        lever_arm_m: Sensor origin in the body ``p_bs`` [m]; empty = see above.
        sensor_rotation_xyzw: Sensor orientation in the body ``q_bs``; empty = see above.
        position_std_m: Position noise σ [m]; None = ``measurement.position_std_m``.
        orientation_std_rad: Orientation noise σ [rad]; None = ``measurement.orientation_std_rad``.
        time_offset_s: Added to this sensor's stamps [s] (on top of ``--pose-time-offset``).
    """

    topic: str
    lever_arm_m: tuple[float, ...] = ()
    sensor_rotation_xyzw: tuple[float, ...] = ()
    position_std_m: float | None = None
    orientation_std_rad: float | None = None
    time_offset_s: float = 0.0

    def __post_init__(self) -> None:
        if not self.topic:
            msg = "a [[sensors]] table needs its topic"
            raise ValueError(msg)
        _check_extrinsics(self.lever_arm_m, self.sensor_rotation_xyzw)
        for name, top in (
            ("position_std_m", MAX_POSITION_STD_M),
            ("orientation_std_rad", MAX_ORIENTATION_STD_RAD),
        ):
            value = getattr(self, name)
            if value is not None and not (0 < value <= top):
                msg = f"sensor {self.topic!r}: {name} must be a finite number in (0, {top:g}], got {value}"
                raise ValueError(msg)
        if not (math.isfinite(self.time_offset_s) and abs(self.time_offset_s) <= MAX_SENSOR_TIME_OFFSET_S):
            msg = (
                f"sensor {self.topic!r}: time_offset_s must be a finite number within "
                f"±{MAX_SENSOR_TIME_OFFSET_S:g} s, got {self.time_offset_s}"
            )
            raise ValueError(msg)


MAX_SENSOR_TIME_OFFSET_S = 7 * 86400.0
"""Largest ``[[sensors]] time_offset_s`` magnitude [s] (one week, as ``--pose-time-offset``)."""


MAX_LEVER_ARM_M = 100.0
"""Largest lever-arm component [m] (``estwork.cli.options.MAX_LEVER_ARM_M``, the ``--lever-arm`` limit)."""


def _check_extrinsics(lever_arm_m: tuple[float, ...], sensor_rotation_xyzw: tuple[float, ...]) -> None:
    """Refuse a lever arm that is not 3 finite values or a rotation that is not a unit quaternion."""
    if lever_arm_m and len(lever_arm_m) != 3:
        msg = f"lever_arm_m needs 3 values, got {len(lever_arm_m)}"
        raise ValueError(msg)
    if sensor_rotation_xyzw and len(sensor_rotation_xyzw) != 4:
        msg = f"sensor_rotation_xyzw needs 4 values, got {len(sensor_rotation_xyzw)}"
        raise ValueError(msg)
    _finite("lever_arm_m", lever_arm_m)
    _finite("sensor_rotation_xyzw", sensor_rotation_xyzw)
    if any(abs(v) > MAX_LEVER_ARM_M for v in lever_arm_m):
        msg = (
            f"lever_arm_m must be within ±{MAX_LEVER_ARM_M:g} m on each axis (the sensor's origin in the "
            f"body, metres), got {list(lever_arm_m)}"
        )
        raise ValueError(msg)
    if sensor_rotation_xyzw:
        norm = math.sqrt(sum(v * v for v in sensor_rotation_xyzw))
        if abs(norm - 1.0) > 1e-3:
            msg = (
                f"sensor_rotation_xyzw must be a unit quaternion (x, y, z, w), got |q| = {norm:.6g}; "
                "the identity is [0, 0, 0, 1]"
            )
            raise ValueError(msg)


IMU_ORIENTATIONS = ("attitude", "force_aligned")
"""What an IMU orientation output can be (:attr:`Tuning.imu_orientation`)."""


@dataclass(frozen=True, slots=True)
class Tuning:
    """Everything that tunes one filter.

    Attributes:
        initial: Initial state and covariance.
        process: Process noise.
        measurement: Pose-sensor noise.
        gate: Innovation gate.
        lever_arm_m: Sensor origin in the body ``p_bs`` [m]; empty = from the log, else zero.
        sensor_rotation_xyzw: Sensor orientation in the body ``q_bs``; empty = from the log.
        gravity_mps2: |g| [m/s²].
        imu_orientation: What the IMU's orientation output is, for the filters that take it as
            their attitude (``ekf`` family, ``ukf``): ``attitude`` — an attitude estimate, the
            accelerometer bias acts along all three body axes, ``a_w = R (f − b_a) + g`` (the
            seed's model); ``force_aligned`` — a pseudo-AHRS that turns the measured specific
            force onto the true one (estwork's simulator, as the contest's IMU), so only the
            bias along the measured force remains, ``a_w = R (f − f̂ f̂ᵀ b_a) + g`` with
            ``f̂ = f/|f|`` (see :func:`estwork.filters.models.seed_bias_matrix`).
        ukf_alpha: Spread of the UKF sigma points (Merwe).
        ukf_beta: UKF prior-knowledge parameter.
        ukf_kappa: UKF secondary scaling.
        sensors: Per-sensor tables of a log with several pose sensors (``[[sensors]]``), by topic.
    """

    initial: InitialTuning = field(default_factory=InitialTuning)
    process: ProcessTuning = field(default_factory=ProcessTuning)
    measurement: MeasurementTuning = field(default_factory=MeasurementTuning)
    gate: GateTuning = field(default_factory=GateTuning)
    lever_arm_m: tuple[float, ...] = ()
    sensor_rotation_xyzw: tuple[float, ...] = ()
    gravity_mps2: float = 9.81
    imu_orientation: str = "attitude"
    ukf_alpha: float = 1e-3
    ukf_beta: float = 2.0
    ukf_kappa: float = 0.0
    sensors: tuple[SensorTuning, ...] = ()

    def __post_init__(self) -> None:
        _check_extrinsics(self.lever_arm_m, self.sensor_rotation_xyzw)
        topics = [s.topic for s in self.sensors]
        if len(set(topics)) != len(topics):
            msg = f"[[sensors]] names a topic twice: {topics}"
            raise ValueError(msg)
        if not (self.gravity_mps2 > 0 and math.isfinite(self.gravity_mps2)):
            msg = f"gravity_mps2 must be a finite number > 0, got {self.gravity_mps2}"
            raise ValueError(msg)
        if self.imu_orientation not in IMU_ORIENTATIONS:
            msg = (
                f"imu_orientation must be one of {', '.join(IMU_ORIENTATIONS)}, got {self.imu_orientation!r}"
            )
            raise ValueError(msg)
        if not (self.ukf_alpha > 0 and math.isfinite(self.ukf_alpha)):
            msg = f"ukf_alpha must be a finite number > 0, got {self.ukf_alpha}"
            raise ValueError(msg)
        _finite("ukf_beta, ukf_kappa", (self.ukf_beta, self.ukf_kappa))

    def with_lever_arm(self, p_bs: tuple[float, float, float]) -> Tuning:
        """A copy with the lever arm set."""
        return replace(self, lever_arm_m=tuple(float(v) for v in p_bs))

    def sensor(self, topic: str) -> SensorTuning | None:
        """The ``[[sensors]]`` table of ``topic``, or None."""
        return next((s for s in self.sensors if s.topic == topic), None)


SEED_EKF = Tuning(
    process=ProcessTuning(
        position_step_var_m2=1.6e-10, velocity_step_var_m2ps2=1.6e-10, accel_bias_step_var_m2ps4=1.6e-7
    ),
    measurement=MeasurementTuning(position_std_m=0.01, use_message_covariance=False),
)
"""The seed solution's noise (EuRoC 2014 C3 slides): Q per step, R = 1e-4 I.

Its initial state (x0 = [0, 0, 0.08, 0, 0, 0, 0.2, 0.1, −0.3] with P0 = 0, the contest
simulator's start and accelerometer offset) is not a default: on any other log, and on the
shipped tasks, whose start differs, it holds the filter at a wrong state with no
uncertainty; the initial state comes from ``--init`` (the data when not given).
``tunings/seed_c3_ekf.toml`` holds all the slide values, x0 and P0 included.
"""


def load_tuning(path: str | Path) -> Tuning:
    """Read a tuning TOML file (unknown keys are errors that name their path)."""
    return load_config(path, Tuning)
