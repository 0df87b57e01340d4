"""What a log says about its own sensors: IMU noise and sensor extrinsics.

IMU messages (``sensor_msgs/Imu``) may carry per-sample covariances (REP 145:
element 0 = −1 means "not given", all zeros "unknown"); the loader keeps their
diagonals as ``var_*`` columns, and :func:`imu_noise_from_variances` turns them
into densities.  EuRoC ASL folders carry a ``sensor.yaml`` per stream: ``imu0`` gives the IMU's
continuous-time noise model (``gyroscope_noise_density`` [rad/s/√Hz],
``gyroscope_random_walk`` [rad/s²/√Hz], ``accelerometer_noise_density``
[m/s²/√Hz], ``accelerometer_random_walk`` [m/s³/√Hz]) and every stream its
``T_BS`` (the sensor frame in the body frame; for ``leica0`` the prism's lever arm).
The files are read with a small ``key: value`` parser, since EuRoC's OpenCV-style
YAML (``%YAML:1.0``) trips strict YAML loaders.

A ``sensor.yaml`` that gives some noise keys and lacks others yields a
:class:`~estwork.errors.DataWarning` naming the missing keys (the replay goes on
with the filter's values for those); a negative, zero or non-numeric value is a
:class:`~estwork.errors.DataError`.
"""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd

from estwork.errors import DataError, DataWarning
from estwork.io.euroc import POSE_STREAMS, euroc_root, read_t_bs
from estwork.io.log import Log
from estwork.io.schema import IMU_VAR_COLUMNS

__all__ = [
    "IMU_NOISE_KEYS",
    "ImuNoise",
    "SensorDescription",
    "SensorFrame",
    "describe_euroc",
    "describe_log",
    "format_description",
    "imu_noise_from_variances",
    "read_imu_noise",
]

IMU_NOISE_KEYS: dict[str, str] = {
    "gyroscope_noise_density": "gyro_noise_density_radps_per_rthz",
    "gyroscope_random_walk": "gyro_bias_rw_radps2_per_rthz",
    "accelerometer_noise_density": "accel_noise_density_mps2_per_rthz",
    "accelerometer_random_walk": "accel_bias_rw_mps3_per_rthz",
}
"""EuRoC ``sensor.yaml`` key → the :class:`~estwork.filters.tuning.ProcessTuning` field it sets."""

_SCALAR = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*:\s*([^#\n\[]*?)\s*(?:#.*)?$", re.MULTILINE)


@dataclass(frozen=True, slots=True)
class ImuNoise:
    """An IMU's continuous-time noise model, as the data describes it.

    Attributes:
        values: :class:`~estwork.filters.tuning.ProcessTuning` field name → value, in that
            field's units (``*_density_*_per_rthz``, ``*_rw_*``); only the values given.
        source: Where they came from (a file path, or ``imu messages``).
        rate_hz: The nominal sample rate the description states [Hz], or None.
    """

    values: dict[str, float]
    source: str
    rate_hz: float | None = None


@dataclass(frozen=True, slots=True)
class SensorFrame:
    """A sensor's extrinsics ``T_bs``.

    Attributes:
        stream: Stream name (``imu0``, ``leica0``, ``vicon0``).
        p_bs: Sensor origin in the body frame [m], shape (3,).
        q_bs: Sensor orientation in the body frame (x, y, z, w).
        source: File it came from.
    """

    stream: str
    p_bs: tuple[float, float, float]
    q_bs: tuple[float, float, float, float]
    source: str


@dataclass(frozen=True, slots=True)
class SensorDescription:
    """Everything a log states about its sensors' noise and extrinsics.

    Attributes:
        imu: The IMU noise model, or None when the log gives none.
        frames: Extrinsics by stream.
        pose_position_std_m: Pose-sensor position noise the data states [m], or None.
        pose_source: Where ``pose_position_std_m`` came from ("" when None).
    """

    imu: ImuNoise | None = None
    frames: dict[str, SensorFrame] = field(default_factory=dict)
    pose_position_std_m: float | None = None
    pose_source: str = ""

    @property
    def empty(self) -> bool:
        """Whether the log describes nothing."""
        return self.imu is None and not self.frames and self.pose_position_std_m is None


def _scalars(text: str) -> dict[str, str]:
    return {m.group(1): m.group(2) for m in _SCALAR.finditer(text) if m.group(2)}


def read_imu_noise(sensor_yaml: Path) -> ImuNoise | None:
    """The noise model of an IMU ``sensor.yaml`` (EuRoC keys), or None if it gives none.

    Args:
        sensor_yaml: The file.

    Returns:
        The values it gives (a subset of :data:`IMU_NOISE_KEYS`), or None when it has none.

    Raises:
        DataError: A noise value is not a positive finite number.
    """
    if not sensor_yaml.is_file():
        return None
    raw = _scalars(sensor_yaml.read_text(errors="replace"))
    values: dict[str, float] = {}
    for key, name in IMU_NOISE_KEYS.items():
        if key not in raw:
            continue
        try:
            value = float(raw[key])
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and value > 0):
            msg = f"{sensor_yaml}: {key} must be a positive number, got {raw[key]!r}; fix it or pass --config"
            raise DataError(msg)
        values[name] = value
    if not values:
        return None
    missing = [k for k in IMU_NOISE_KEYS if IMU_NOISE_KEYS[k] not in values]
    if missing:
        msg = f"{sensor_yaml}: no {', '.join(missing)}; the filter's values are used for those"
        warnings.warn(msg, DataWarning, stacklevel=2)
    rate: float | None = None
    if "rate_hz" in raw:
        try:
            rate = float(raw["rate_hz"])
        except ValueError:
            rate = None
    return ImuNoise(values, str(sensor_yaml), rate)


def describe_euroc(path: Path) -> SensorDescription:
    """The sensor description of a EuRoC ASL folder (empty when ``path`` is none).

    Args:
        path: The folder (holding ``mav0`` or the stream folders).

    Returns:
        The IMU noise of ``imu0/sensor.yaml`` and the ``T_BS`` of every stream that has one.

    Raises:
        DataError: A noise value is not a positive number.
    """
    root = euroc_root(path)
    if root is None:
        return SensorDescription()
    imu = read_imu_noise(root / "imu0" / "sensor.yaml")
    frames: dict[str, SensorFrame] = {}
    for stream in ("imu0", *POSE_STREAMS):
        yaml = root / stream / "sensor.yaml"
        t_bs = read_t_bs(yaml)
        if t_bs is not None:
            frames[stream] = SensorFrame(stream, t_bs[0], t_bs[1], str(yaml))
    return SensorDescription(imu=imu, frames=frames)


def format_description(desc: SensorDescription) -> str:
    """The description as lines of text for ``estwork info`` ("" when it is empty)."""
    if desc.empty:
        return ""
    lines = ["sensors (as the log describes them):"]
    if desc.imu is not None:
        rate = f" at {desc.imu.rate_hz:g} Hz" if desc.imu.rate_hz else ""
        lines.append(f"  imu noise{rate} ({desc.imu.source}):")
        lines.extend(f"    {name} = {value:.6g}" for name, value in desc.imu.values.items())
    if desc.pose_position_std_m is not None:
        lines.append(f"  pose position std {desc.pose_position_std_m:.6g} m ({desc.pose_source})")
    for frame in desc.frames.values():
        p = ", ".join(f"{v:.6g}" for v in frame.p_bs)
        q = ", ".join(f"{v:.6g}" for v in frame.q_bs)
        lines.append(f"  {frame.stream}: p_bs [{p}] m, q_bs xyzw [{q}] ({frame.source})")
    return "\n".join(lines)


def describe_log(log: Log) -> SensorDescription:
    """What a loaded log says about its sensors (EuRoC ``sensor.yaml`` files; empty otherwise).

    Args:
        log: The log (``meta.format`` and ``meta.source`` say where to look).

    Returns:
        The description.

    Raises:
        DataError: A ``sensor.yaml`` noise value is not a positive number.
    """
    desc = SensorDescription()
    if log.meta.format == "euroc" and log.meta.source:
        desc = describe_euroc(Path(log.meta.source))
    from_messages = imu_noise_from_variances(log.imu, f"{log.meta.imu_topic or 'imu'} messages")
    if from_messages is not None:
        merged = {**(desc.imu.values if desc.imu else {}), **from_messages.values}
        desc = replace(desc, imu=ImuNoise(merged, from_messages.source, from_messages.rate_hz))
    return desc


def imu_noise_from_variances(imu: pd.DataFrame, source: str) -> ImuNoise | None:
    """White-noise densities from the per-sample variances IMU messages carry (``var_w*``, ``var_a*``).

    A sample at rate ``1/dt`` with per-sample variance σ² corresponds to a white-noise
    density ``σ·sqrt(dt)`` (σ² = density² / dt); ``dt`` is the median IMU step.  The
    density is that of the mean variance over the three axes (median over messages).

    Args:
        imu: The IMU frame (index ``t_ns``).
        source: Label for the provenance.

    Returns:
        ``gyro_noise_density_radps_per_rthz`` and/or ``accel_noise_density_mps2_per_rthz``, or None.
    """
    if len(imu) < 2:
        return None
    dt_s = float(np.median(np.diff(imu.index.to_numpy()))) * 1e-9
    values: dict[str, float] = {}
    for cols, name in (
        (IMU_VAR_COLUMNS[:3], "gyro_noise_density_radps_per_rthz"),
        (IMU_VAR_COLUMNS[3:], "accel_noise_density_mps2_per_rthz"),
    ):
        if all(c in imu.columns for c in cols):
            var = float(np.median(imu[list(cols)].to_numpy().mean(axis=1)))
            if var > 0 and dt_s > 0:
                values[name] = math.sqrt(var * dt_s)
    if not values:
        return None
    return ImuNoise(values, f"{source} (REP 145 covariances, σ·sqrt(dt) at dt {dt_s:.4g} s)", 1.0 / dt_s)
