"""Scenario parameters as frozen dataclasses (read from TOML by :mod:`estwork.sim.scenario`).

A scenario nests the vehicle (:class:`~estwork.vehicle.params.VehicleParams`) and the
controller gains (:class:`~estwork.control.params.ControllerParams`), which live in the
packages that own them.  Defaults are the EuRoC 2014 Challenge 3 simulator's
(RotorS/euroc_simulator, see DESIGN §6): the AscTec Firefly, the hector IMU with the
contest offsets, the 10 Hz pose sensor delivered 0.1 s late, and no wind.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from estwork.config import require_non_negative, require_positive
from estwork.control.params import ControllerParams
from estwork.vehicle.params import VehicleParams

__all__ = [
    "MAX_DURATION_S",
    "MAX_SEED",
    "MIN_DURATION_S",
    "ImuParams",
    "PoseSensorParams",
    "ReferenceParams",
    "ScenarioParams",
    "WindParams",
    "ticks_per_sample",
]

MIN_DURATION_S = 1.0
"""Shortest scenario ``duration_s`` [s]: ``estwork.cli.options.MIN_SIM_DURATION_S`` (written out
here because ``sim`` may not import ``cli``; tests/bad_input/test_scenario_values.py checks they agree)."""
MAX_DURATION_S = 3600.0
"""Longest scenario ``duration_s`` [s]: ``estwork.cli.options.MAX_SIM_DURATION_S`` (3.6 million
physics steps at 1 kHz)."""
MAX_SEED = 2**63 - 1
"""Largest scenario ``seed``: ``estwork.cli.options.MAX_SEED``."""


def ticks_per_sample(name: str, rate_hz: float, imu_rate_hz: float) -> int:
    """IMU periods between two samples of a sensor or controller running at ``rate_hz``.

    The simulator steps sensors and controller on IMU ticks, so it honours a rate only when
    it divides the IMU rate.

    Args:
        name: Key of the rate, for messages (``pose.rate_hz``).
        rate_hz: The rate asked for [Hz].
        imu_rate_hz: The IMU (simulation tick) rate [Hz].

    Returns:
        ``imu_rate_hz / rate_hz``, an integer >= 1.

    Raises:
        ValueError: ``rate_hz`` is above the IMU rate or does not divide it (names key, value and limit).
    """
    ratio = imu_rate_hz / rate_hz
    ticks = round(ratio)
    if ticks < 1 or abs(ratio - ticks) > 1e-9 * ratio:
        msg = (
            f"{name} ({rate_hz:g}) must be at most imu.rate_hz ({imu_rate_hz:g}) and divide it: the "
            f"simulator runs it on IMU ticks; use {imu_rate_hz:g} Hz or {imu_rate_hz:g}/N "
            f"(e.g. {imu_rate_hz / 2:g}, {imu_rate_hz / 10:g})"
        )
        raise ValueError(msg)
    return ticks


def _require_direction(
    name: str, direction: tuple[float, float, float], magnitude_key: str, magnitude: float
) -> None:
    """A finite direction, and not zero where the force or speed ``magnitude_key`` it points is not."""
    if not all(math.isfinite(v) for v in direction):
        msg = f"{name} must be three finite numbers, got {list(direction)}"
        raise ValueError(msg)
    if magnitude > 0 and not any(direction):
        msg = (
            f"{name} is {list(direction)} while {magnitude_key} is {magnitude:g}: the wind would point "
            f"nowhere; give a non-zero {name} (or {magnitude_key} = 0 for none)"
        )
        raise ValueError(msg)


@dataclass(frozen=True, slots=True)
class ImuParams:
    """The 2014 hector IMU: constant offset, slow drift, white noise; a pseudo-AHRS attitude."""

    rate_hz: float = 100.0
    accel_offset_mps2: tuple[float, float, float] = (0.2, 0.1, -0.3)
    gyro_offset_radps: tuple[float, float, float] = (-0.02, 0.008, -0.01)
    accel_noise_std_mps2: float = 0.04
    gyro_noise_std_radps: float = 0.0033937
    accel_drift_mps2: float = 2.5456
    accel_drift_frequency_hz: float = 1.0 / 3600.0
    gyro_drift_radps: float = 0.016455
    gyro_drift_frequency_hz: float = 1.0 / 3600.0
    orientation_output: bool = True
    """Report the attitude tilted by the accelerometer error (the contest's pseudo-AHRS)."""

    def __post_init__(self) -> None:
        require_positive(rate_hz=self.rate_hz)
        require_non_negative(
            accel_noise_std_mps2=self.accel_noise_std_mps2,
            gyro_noise_std_radps=self.gyro_noise_std_radps,
            accel_drift_mps2=self.accel_drift_mps2,
            gyro_drift_radps=self.gyro_drift_radps,
            accel_drift_frequency_hz=self.accel_drift_frequency_hz,
            gyro_drift_frequency_hz=self.gyro_drift_frequency_hz,
        )


@dataclass(frozen=True, slots=True)
class PoseSensorParams:
    """The 6-DoF pose sensor: sensor frame measured, stamped at capture, delivered late.

    ``topic`` names a further sensor of ``extra_poses`` (the first is ``/pose``);
    ``position_only`` makes it a position sensor (``PointStamped``, no orientation).
    """

    rate_hz: float = 10.0
    delay_s: float = 0.1
    position_std_m: float = 0.01
    orientation_std_rad: float = 0.017
    p_bs_m: tuple[float, float, float] = (0.03, -0.07, 0.1)
    rpy_bs_rad: tuple[float, float, float] = (0.2, -0.1, 0.3)
    topic: str = ""
    position_only: bool = False

    def __post_init__(self) -> None:
        require_positive(rate_hz=self.rate_hz)
        require_non_negative(
            delay_s=self.delay_s,
            position_std_m=self.position_std_m,
            orientation_std_rad=self.orientation_std_rad,
        )


@dataclass(frozen=True, slots=True)
class WindParams:
    """The contest wind plugin: a mean force, a gust window, and an air velocity for rotor drag."""

    force_n: float = 0.0
    direction: tuple[float, float, float] = (1.0, 0.0, 0.0)
    gust_force_n: float = 0.0
    gust_direction: tuple[float, float, float] = (0.0, 1.0, 0.0)
    gust_start_s: float = 10.0
    gust_duration_s: float = 0.0
    air_speed_mps: float = 0.0
    air_direction: tuple[float, float, float] = (1.0, 0.0, 0.0)
    normalize_directions: bool = True
    """False reproduces the July-2014 plugin, which applied the direction vectors unnormalised."""

    def __post_init__(self) -> None:
        require_non_negative(
            force_n=self.force_n,
            gust_force_n=self.gust_force_n,
            gust_start_s=self.gust_start_s,
            gust_duration_s=self.gust_duration_s,
            air_speed_mps=self.air_speed_mps,
        )
        _require_direction("direction", self.direction, "force_n", self.force_n)
        gusty = self.gust_force_n if self.gust_duration_s > 0 else 0.0
        _require_direction("gust_direction", self.gust_direction, "gust_force_n", gusty)
        _require_direction("air_direction", self.air_direction, "air_speed_mps", self.air_speed_mps)


@dataclass(frozen=True, slots=True)
class ReferenceParams:
    """The reference the controller tracks.

    ``kind``: ``hover`` (hold ``position_m``), ``figure8`` (a horizontal figure-eight of
    ``amplitude_m`` around ``position_m`` with ``period_s``, starting after ``start_s``) or
    ``step_climb`` (climb by ``step_m`` every ``period_s`` after ``start_s``).
    """

    kind: str = "hover"
    position_m: tuple[float, float, float] = (0.0, 0.0, 1.0)
    yaw_rad: float = 0.0
    amplitude_m: float = 1.0
    period_s: float = 10.0
    step_m: float = 0.5
    start_s: float = 5.0

    def __post_init__(self) -> None:
        if self.kind not in ("hover", "figure8", "step_climb"):
            msg = f"reference kind must be hover, figure8 or step_climb, got {self.kind!r}"
            raise ValueError(msg)
        require_positive(period_s=self.period_s)
        require_non_negative(start_s=self.start_s, amplitude_m=self.amplitude_m)


@dataclass(frozen=True, slots=True)
class ScenarioParams:
    """A whole simulated flight."""

    name: str = "scenario"
    duration_s: float = 60.0
    physics_rate_hz: float = 1000.0
    seed: int = 0
    initial_position_m: tuple[float, float, float] = (0.0, 0.0, 1.0)
    start_time_ns: int = 1_000_000_000_000
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    imu: ImuParams = field(default_factory=ImuParams)
    pose: PoseSensorParams = field(default_factory=PoseSensorParams)
    wind: WindParams = field(default_factory=WindParams)
    reference: ReferenceParams = field(default_factory=ReferenceParams)
    controller: ControllerParams = field(default_factory=ControllerParams)
    extra_poses: tuple[PoseSensorParams, ...] = ()

    def __post_init__(self) -> None:
        require_positive(duration_s=self.duration_s, physics_rate_hz=self.physics_rate_hz)
        if not MIN_DURATION_S <= self.duration_s <= MAX_DURATION_S:
            msg = (
                f"duration_s must be {MIN_DURATION_S:g} to {MAX_DURATION_S:g} s (1 h), got "
                f"{self.duration_s:g}; fly a longer mission as several scenarios"
            )
            raise ValueError(msg)
        if not 0 <= self.seed <= MAX_SEED:
            msg = f"seed must be an integer from 0 to 2**63 - 1, got {self.seed}"
            raise ValueError(msg)
        topics = ["/pose", *(p.topic for p in self.extra_poses)]
        if "" in topics or len(set(topics)) != len(topics) or any(not t.startswith("/") for t in topics):
            msg = (
                f"each [[extra_poses]] sensor needs its own topic starting with '/' (not /pose), got "
                f"{topics[1:]}"
            )
            raise ValueError(msg)
        if self.physics_rate_hz < 1000.0:
            msg = f"physics_rate_hz must be at least 1000, got {self.physics_rate_hz}"
            raise ValueError(msg)
        for name, rate in (
            ("imu.rate_hz", self.imu.rate_hz),
            ("pose.rate_hz", self.pose.rate_hz),
            ("controller.rate_hz", self.controller.rate_hz),
            *((f"extra_poses[{i}].rate_hz", p.rate_hz) for i, p in enumerate(self.extra_poses)),
        ):
            ratio = self.physics_rate_hz / rate
            if abs(ratio - round(ratio)) > 1e-9:
                msg = f"{name} ({rate}) must divide physics_rate_hz ({self.physics_rate_hz})"
                raise ValueError(msg)
        for name, rate in (
            ("pose.rate_hz", self.pose.rate_hz),
            ("controller.rate_hz", self.controller.rate_hz),
            *((f"extra_poses[{i}].rate_hz", p.rate_hz) for i, p in enumerate(self.extra_poses)),
        ):
            ticks_per_sample(name, rate, self.imu.rate_hz)
