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

The densities of a ``sensor.yaml`` describe the IMU at rest (a datasheet or an
Allan-variance fit; EuRoC's file says "static"), and a flying multirotor's IMU sees
rotor vibration on top.  The established practice (Kalibr's IMU-noise-model wiki:
inflate the static values for real-world use, commonly tenfold) is applied where the
values are handed to a filter: :meth:`ImuNoise.for_filter` multiplies the white-noise
densities of a static description by :data:`STATIC_NOISE_INFLATION` and says so in
the note that becomes the provenance; the bias random walks are used as given.
Per-sample covariances that IMU messages carry are used as given.

A pose stream whose ``sensor.yaml`` names a laser tracker or a motion-capture system
(its ``comment``, as EuRoC's ``leica0`` does: "Leica Nova MS50") but states no noise
gets the device class's position noise (:data:`TRACKER_POSITION_STD_M`) instead of the
filter's generic default.  A laser tracker's positions are also not stamped by
the IMU's clock: a total station measures on its own and hands each position to the
logging computer, which stamps it on arrival, so when within its period a sample was
taken is unknown.  Such a stream, when its stamps show it (their period scatters by
more than a sampling clock's would, :data:`CLOCK_PERIOD_SPREAD_S`), gets the stamp
jitter of a sample instant uniform over one period, σ_t = T/√12
(:func:`arrival_stamp_jitter`; :class:`~estwork.filters.tuning.MeasurementTuning`'s
``stamp_jitter_s`` turns it into a position variance σ_t² v²).  The mean of that
uniform error, T/2, is part of the stream's clock offset (``--pose-time-offset``).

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
from estwork.typing import IntArray

__all__ = [
    "ARRIVAL_STAMPED_TRACKERS",
    "CLOCK_PERIOD_SPREAD_S",
    "IMU_NOISE_KEYS",
    "INFLATED_KEYS",
    "STATIC_NOISE_INFLATION",
    "TRACKER_POSITION_STD_M",
    "ImuNoise",
    "SensorDescription",
    "SensorFrame",
    "arrival_stamp_jitter",
    "describe_euroc",
    "describe_log",
    "format_description",
    "imu_noise_from_variances",
    "read_imu_noise",
    "read_tracker_class",
    "read_tracker_noise",
]

IMU_NOISE_KEYS: dict[str, str] = {
    "gyroscope_noise_density": "gyro_noise_density_radps_per_rthz",
    "gyroscope_random_walk": "gyro_bias_rw_radps2_per_rthz",
    "accelerometer_noise_density": "accel_noise_density_mps2_per_rthz",
    "accelerometer_random_walk": "accel_bias_rw_mps3_per_rthz",
}
"""EuRoC ``sensor.yaml`` key → the :class:`~estwork.filters.tuning.ProcessTuning` field it sets."""

STATIC_NOISE_INFLATION = 10.0
"""Factor on the white-noise densities of a static (datasheet / Allan) IMU description.

Kalibr's IMU-noise-model wiki advises inflating the static values for real use
(vibration, temperature, unmodelled errors), tenfold being the usual choice; VINS-Mono's
EuRoC configuration uses 40× (accelerometer) and 24× (gyro) the ADIS16448's datasheet
densities.  Checked on EuRoC MH_01 (Leica) and V1_01/V1_02: see the README's tune section."""

INFLATED_KEYS: tuple[str, ...] = ("accel_noise_density_mps2_per_rthz", "gyro_noise_density_radps_per_rthz")
"""The fields :data:`STATIC_NOISE_INFLATION` applies to (the bias random walks are kept)."""

TRACKER_POSITION_STD_M: dict[str, tuple[float, str]] = {
    "leica": (
        3.0e-3 / math.sqrt(3.0),
        "laser tracker default: Leica MS50 tracking-mode distance 3 mm (1σ, ISO 17123-4) along the "
        "line of sight, angles negligible, ≈ 1.7 mm per axis",
    ),
    "vicon": (1.0e-3, "motion-capture default: 1 mm per axis (Vicon-class, sub-mm static)"),
    "optitrack": (1.0e-3, "motion-capture default: 1 mm per axis (OptiTrack-class, sub-mm static)"),
}
"""Word in a pose stream's ``sensor.yaml`` comment → per-axis position noise [m] and why."""

ARRIVAL_STAMPED_TRACKERS: frozenset[str] = frozenset({"leica"})
"""Tracker classes (words of :data:`TRACKER_POSITION_STD_M`) whose positions are stamped on arrival.

A total station (Leica MS50) tracks the prism on its own and sends each position over its
link to the logging computer, which stamps it when it arrives: nothing ties the instant of
the measurement to the IMU's clock, and the sensor description states no stamp accuracy.
EuRoC MH_01's ``leica0`` stamps show it: 1 ms resolution, periods scattered over 44–54 ms
around a median of 51 ms (not the nominal 50 ms), a sixth of them longer than 1.5 periods
(missed samples).  Motion-capture systems are left out: their frames are exposed by one
strobe-synchronised camera clock, so the instant of a frame is known within its transport
latency, a constant offset."""

CLOCK_PERIOD_SPREAD_S = 0.5e-3
"""Largest standard deviation [s] of the periods of a stream stamped by a sampling clock.

A crystal clock's own jitter is microseconds; stamps rounded to 1 ms add an error uniform
over 1 ms to each stamp, so a period (the difference of two) scatters by 1 ms/√6 = 0.41 ms.
A wider scatter means the stamps were taken on arrival."""

_SCALAR = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*:\s*([^#\n\[]*?)\s*(?:#.*)?$", re.MULTILINE)


@dataclass(frozen=True, slots=True)
class ImuNoise:
    """An IMU's continuous-time noise model, as the data describes it.

    Attributes:
        values: :class:`~estwork.filters.tuning.ProcessTuning` field name → value, in that
            field's units (``*_density_*_per_rthz``, ``*_rw_*``); only the values given.
        source: Where they came from (a file path, or ``imu messages``).
        rate_hz: The nominal sample rate the description states [Hz], or None.
        static_keys: The fields whose values describe the sensor at rest (a ``sensor.yaml``
            datasheet or Allan fit), which :meth:`for_filter` inflates.
    """

    values: dict[str, float]
    source: str
    rate_hz: float | None = None
    static_keys: frozenset[str] = frozenset()

    def for_filter(self) -> dict[str, tuple[float, str]]:
        """The values a filter uses, each with a note on where it came from.

        Returns:
            Field name → (value in the field's units, note): the static white-noise densities
            (:data:`INFLATED_KEYS`) times :data:`STATIC_NOISE_INFLATION`, the rest as given.
        """
        out: dict[str, tuple[float, str]] = {}
        for name, value in self.values.items():
            if name in self.static_keys and name in INFLATED_KEYS:
                note = f"{self.source} ×{STATIC_NOISE_INFLATION:g} (static density inflated for vibration)"
                out[name] = (value * STATIC_NOISE_INFLATION, note)
            else:
                out[name] = (value, self.source)
        return out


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
        tracker_std_m: Pose stream → (per-axis position noise [m], why) for streams whose
            description names a tracker class (:data:`TRACKER_POSITION_STD_M`) but no noise.
        tracker_class: Pose stream → the tracker class its description names (a key of
            :data:`TRACKER_POSITION_STD_M`).
        stamp_jitter_s: Pose stream → (stamp error σ_t [s], why) for an arrival-stamped
            tracker stream of the loaded log (:func:`arrival_stamp_jitter`).
    """

    imu: ImuNoise | None = None
    frames: dict[str, SensorFrame] = field(default_factory=dict)
    pose_position_std_m: float | None = None
    pose_source: str = ""
    tracker_std_m: dict[str, tuple[float, str]] = field(default_factory=dict)
    tracker_class: dict[str, str] = field(default_factory=dict)
    stamp_jitter_s: dict[str, tuple[float, str]] = field(default_factory=dict)

    @property
    def empty(self) -> bool:
        """Whether the log describes nothing."""
        return (
            self.imu is None
            and not self.frames
            and self.pose_position_std_m is None
            and not self.tracker_std_m
            and not self.stamp_jitter_s
        )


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
    return ImuNoise(values, str(sensor_yaml), rate, static_keys=frozenset(values))


def read_tracker_class(sensor_yaml: Path) -> str | None:
    """The tracker class a pose stream's ``sensor.yaml`` names, or None.

    Args:
        sensor_yaml: The stream's file; its ``comment`` names the device (EuRoC ``leica0``:
            "Position measurement from a Leica Nova MS50.").

    Returns:
        The first key of :data:`TRACKER_POSITION_STD_M` found in the comment, or None when
        the file is absent or names none.
    """
    if not sensor_yaml.is_file():
        return None
    comment = _scalars(sensor_yaml.read_text(errors="replace")).get("comment", "").lower()
    return next((word for word in TRACKER_POSITION_STD_M if word in comment), None)


def read_tracker_noise(sensor_yaml: Path) -> tuple[float, str] | None:
    """The tracker-class position noise of a pose stream's ``sensor.yaml``, or None.

    Args:
        sensor_yaml: The stream's file (see :func:`read_tracker_class`).

    Returns:
        (per-axis position std [m], note naming the file and the reason), or None when the
        file is absent or names no device of :data:`TRACKER_POSITION_STD_M`.
    """
    word = read_tracker_class(sensor_yaml)
    if word is None:
        return None
    std_m, why = TRACKER_POSITION_STD_M[word]
    return std_m, f"{sensor_yaml}: {why}"


def arrival_stamp_jitter(t_ns: IntArray) -> tuple[float, float, float] | None:
    """The stamp error of a stream stamped on arrival, σ_t = T/√12, or None for clocked stamps.

    When the instant a sample was taken is known only to lie within one period ``T`` before
    its stamp, the stamp's error is uniform over ``T``: mean ``T/2`` (a constant, part of the
    stream's clock offset) and standard deviation ``T/√12``.  ``T`` is the median period.
    The periods within 1.5 ``T`` (missing samples left out) scatter by ``spread``; a stream
    whose spread is at most :data:`CLOCK_PERIOD_SPREAD_S` is stamped by a sampling clock and
    gets None.

    Args:
        t_ns: The stream's stamps [ns], increasing, shape (N,).

    Returns:
        (σ_t [s], T [s], spread [s]), or None (clocked stamps, or fewer than 3 stamps).
    """
    t = np.asarray(t_ns, dtype=np.int64)
    if len(t) < 3:
        return None
    dt_s = np.diff(t).astype(np.float64) * 1e-9
    period_s = float(np.median(dt_s))
    regular = dt_s[dt_s < 1.5 * period_s]
    spread_s = float(np.std(regular)) if len(regular) > 1 else 0.0
    if not (period_s > 0 and spread_s > CLOCK_PERIOD_SPREAD_S):
        return None
    return period_s / math.sqrt(12.0), period_s, spread_s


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
    trackers: dict[str, tuple[float, str]] = {}
    classes: dict[str, str] = {}
    for stream in ("imu0", *POSE_STREAMS):
        yaml = root / stream / "sensor.yaml"
        t_bs = read_t_bs(yaml)
        if t_bs is not None:
            frames[stream] = SensorFrame(stream, t_bs[0], t_bs[1], str(yaml))
        word = read_tracker_class(yaml) if stream in POSE_STREAMS else None
        if word is not None:
            std_m, why = TRACKER_POSITION_STD_M[word]
            trackers[stream] = (std_m, f"{yaml}: {why}")
            classes[stream] = word
    return SensorDescription(imu=imu, frames=frames, tracker_std_m=trackers, tracker_class=classes)


def format_description(desc: SensorDescription) -> str:
    """The description as lines of text for ``estwork info`` ("" when it is empty)."""
    if desc.empty:
        return ""
    lines = ["sensors (as the log describes them):"]
    if desc.imu is not None:
        rate = f" at {desc.imu.rate_hz:g} Hz" if desc.imu.rate_hz else ""
        lines.append(f"  imu noise{rate} ({desc.imu.source}):")
        lines.extend(f"    {name} = {value:.6g}" for name, value in desc.imu.values.items())
        inflated = [n for n in INFLATED_KEYS if n in desc.imu.static_keys and n in desc.imu.values]
        if inflated:
            lines.append(
                f"    (static values: a replay uses the white-noise densities ×{STATIC_NOISE_INFLATION:g} "
                "for vibration; --config overrides)"
            )
    if desc.pose_position_std_m is not None:
        lines.append(f"  pose position std {desc.pose_position_std_m:.6g} m ({desc.pose_source})")
    for stream, (std_m, why) in desc.tracker_std_m.items():
        lines.append(f"  {stream} position std {std_m:.3g} m (no noise stated; {why.split(': ', 1)[-1]})")
    for stream, (jitter_s, why) in desc.stamp_jitter_s.items():
        reason = why.split(": ", 1)[-1]
        lines.append(f"  {stream} stamp jitter {1e3 * jitter_s:.3g} ms (no stamp accuracy stated; {reason})")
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
        The description; for an arrival-stamped tracker stream (:data:`ARRIVAL_STAMPED_TRACKERS`)
        its stamp jitter from the log's pose stamps (:func:`arrival_stamp_jitter`).

    Raises:
        DataError: A ``sensor.yaml`` noise value is not a positive number.
    """
    desc = SensorDescription()
    if log.meta.format == "euroc" and log.meta.source:
        desc = describe_euroc(Path(log.meta.source))
        desc = replace(desc, stamp_jitter_s=_tracker_stamp_jitter(desc, log))
    from_messages = imu_noise_from_variances(log.imu, f"{log.meta.imu_topic or 'imu'} messages")
    if from_messages is not None:
        merged = {**(desc.imu.values if desc.imu else {}), **from_messages.values}
        static = (desc.imu.static_keys if desc.imu else frozenset()) - frozenset(from_messages.values)
        desc = replace(desc, imu=ImuNoise(merged, from_messages.source, from_messages.rate_hz, static))
    return desc


def _tracker_stamp_jitter(desc: SensorDescription, log: Log) -> dict[str, tuple[float, str]]:
    """The stamp jitter of the log's pose stream when it is an arrival-stamped tracker's."""
    stream = log.meta.pose_topic
    word = desc.tracker_class.get(stream or "")
    if stream is None or word not in ARRIVAL_STAMPED_TRACKERS:
        return {}
    found = arrival_stamp_jitter(log.pose.index.to_numpy())
    if found is None:
        return {}
    jitter_s, period_s, spread_s = found
    yaml = desc.tracker_std_m[stream][1].split(": ", 1)[0]
    why = (
        f"{yaml} and the {stream} stamps: laser tracker stamped on arrival (period spread "
        f"{1e3 * spread_s:.2g} ms > {1e3 * CLOCK_PERIOD_SPREAD_S:g} ms of a sampling clock), sample "
        f"instant uniform over its median period T = {1e3 * period_s:.1f} ms: σ_t = T/√12"
    )
    return {stream: (jitter_s, why)}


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
