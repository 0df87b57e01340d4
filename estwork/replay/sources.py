"""Where each tuning value comes from: ``--config`` > the data's description > filter defaults.

:func:`resolve_tuning` merges the three layers value by value and records, for
every leaf of the tuning (dotted key ``process.accel_noise_density_mps2_per_rthz``),
which layer gave it: ``config:<file>``, ``data:<file or stream>``, ``cli:<flag>`` or
``default:<filter>``.  The run's ``config.toml`` stores that map as its
``[provenance]`` table.

The default layer is the filter's registered default tuning when no ``--config``
is given; with a ``--config`` file it is the plain dataclass defaults that the
file is read against (as :func:`~estwork.filters.tuning.load_tuning` always did),
so an existing tuning file keeps meaning what it meant.  When a higher layer sets
a process density, the default's per-step variance of the same block is dropped:
a step variance overrides the density of its block, and would hide the given value.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from estwork.config import from_mapping, read_toml, to_mapping
from estwork.filters.registry import default_tuning
from estwork.filters.tuning import Tuning
from estwork.io.log import Log
from estwork.io.sensors import SensorDescription

__all__ = ["STEP_VAR_OF_DENSITY", "ResolvedTuning", "data_layer", "flatten", "nest", "resolve_tuning"]

STEP_VAR_OF_DENSITY: dict[str, tuple[str, ...]] = {
    "accel_noise_density_mps2_per_rthz": ("position_step_var_m2", "velocity_step_var_m2ps2"),
    "gyro_noise_density_radps_per_rthz": ("attitude_step_var_rad2",),
    "accel_bias_rw_mps3_per_rthz": ("accel_bias_step_var_m2ps4",),
    "gyro_bias_rw_radps2_per_rthz": ("gyro_bias_step_var_rad2ps2",),
    "lever_arm_rw_m_per_rthz": ("lever_arm_step_var_m2",),
}
"""Process density field → the per-step variance fields that override it."""


@dataclass(frozen=True, slots=True)
class ResolvedTuning:
    """A tuning and the source of each of its values.

    Attributes:
        tuning: The merged tuning.
        provenance: Dotted key → source (``config:…``, ``data:…``, ``cli:…``, ``default:…``).
    """

    tuning: Tuning
    provenance: dict[str, str]


def flatten(doc: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested tables as ``{dotted.key: value}`` (lists and scalars are leaves)."""
    out: dict[str, Any] = {}
    for key, value in doc.items():
        dotted = f"{prefix}.{key}" if prefix else key
        if isinstance(value, Mapping):
            out |= flatten(value, dotted)
        else:
            out[dotted] = value
    return out


def nest(flat: Mapping[str, Any]) -> dict[str, Any]:
    """``{dotted.key: value}`` back into nested tables (the inverse of :func:`flatten`)."""
    out: dict[str, Any] = {}
    for dotted, value in flat.items():
        *tables, leaf = dotted.split(".")
        d = out
        for t in tables:
            d = d.setdefault(t, {})
        d[leaf] = value
    return out


def data_layer(desc: SensorDescription, log: Log | None = None) -> tuple[dict[str, Any], dict[str, str]]:
    """The tuning values a log's own description gives, flat, and their sources.

    Args:
        desc: The sensor description (EuRoC ``sensor.yaml``, message covariances).
        log: The log (its ``meta.p_bs``/``q_bs``: the pose sensor's extrinsics), or None.

    Returns:
        Dotted key → value, and dotted key → ``data:<source>``.
    """
    values: dict[str, Any] = {}
    sources: dict[str, str] = {}
    if desc.imu is not None:
        # static (datasheet / Allan) densities come inflated: see estwork.io.sensors
        for name, (value, note) in desc.imu.for_filter().items():
            values[f"process.{name}"] = value
            sources[f"process.{name}"] = f"data:{note}"
    if desc.pose_position_std_m is not None:
        values["measurement.position_std_m"] = desc.pose_position_std_m
        sources["measurement.position_std_m"] = f"data:{desc.pose_source}"
    elif log is not None and log.meta.pose_topic in desc.tracker_std_m:
        std_m, why = desc.tracker_std_m[log.meta.pose_topic]
        values["measurement.position_std_m"] = std_m
        sources["measurement.position_std_m"] = f"data:{why}"
    if log is not None and log.meta.pose_topic in desc.stamp_jitter_s:
        jitter_s, why = desc.stamp_jitter_s[log.meta.pose_topic]
        values["measurement.stamp_jitter_s"] = jitter_s
        sources["measurement.stamp_jitter_s"] = f"data:{why}"
    if log is not None:
        stream = log.meta.pose_topic
        frame = desc.frames.get(stream)
        where = f"data:{frame.source}" if frame is not None else f"data:{log.meta.source} ({stream})"
        if log.meta.p_bs is not None:
            values["lever_arm_m"] = [float(v) for v in log.meta.p_bs]
            sources["lever_arm_m"] = where
        if log.meta.q_bs is not None:
            values["sensor_rotation_xyzw"] = [float(v) for v in log.meta.q_bs]
            sources["sensor_rotation_xyzw"] = where
    return values, sources


def resolve_tuning(
    filter_name: str,
    *,
    config: Path | None = None,
    data: tuple[Mapping[str, Any], Mapping[str, str]] = ({}, {}),
    overrides: Mapping[str, tuple[Any, str]] | None = None,
) -> ResolvedTuning:
    """Merge the tuning layers value by value, highest first: overrides, config, data, defaults.

    Args:
        filter_name: Registered filter (its default tuning is the bottom layer).
        config: A ``--config`` TOML file, or None.
        data: What :func:`data_layer` returns.
        overrides: Dotted key → (value, source) set on the command line (``--lever-arm``, ``--gate``).

    Returns:
        The tuning and the provenance of each value.

    Raises:
        ConfigError: The config file is missing, unreadable, or has an unknown or bad key.
    """
    base = default_tuning(filter_name)
    label = f"default:{filter_name}"
    merged: dict[str, Any] = flatten(to_mapping(base))
    provenance = dict.fromkeys(merged, label)
    data_values, data_sources = data
    config_doc = read_toml(config) if config is not None else {}
    config_flat = flatten(config_doc)
    if config is not None:
        if isinstance(config_doc.get("tuning"), Mapping) and "command" in config_doc:
            from estwork.errors import ConfigError

            msg = (
                f"{config} is a run's resolved config.toml, not a tuning file: give the tuning it holds "
                "as a file of its own (its [tuning] table's contents), or a tune's tuning.toml"
            )
            raise ConfigError(msg)
        # checked now, so that an unknown key is named with the file's path
        from_mapping(Tuning, config_doc, source=str(config))
    layers: list[tuple[dict[str, Any], dict[str, str]]] = [
        (dict(data_values), dict(data_sources)),
        (config_flat, dict.fromkeys(config_flat, f"config:{config}")),
    ]
    if overrides:
        layers.append(({k: v for k, (v, _) in overrides.items()}, {k: s for k, (_, s) in overrides.items()}))
    for values, sources in layers:
        for key, value in values.items():
            if value == [] and key in ("lever_arm_m", "sensor_rotation_xyzw"):
                continue  # empty means "from the log"
            if key.startswith("process.") and key.split(".", 1)[1] in STEP_VAR_OF_DENSITY:
                for step in STEP_VAR_OF_DENSITY[key.split(".", 1)[1]]:
                    step_key = f"process.{step}"
                    dropped = merged.get(step_key) is not None and step_key not in values
                    if dropped and provenance.get(step_key, "").startswith("default"):
                        merged[step_key] = None
                        provenance[step_key] = f"{provenance[step_key]} (dropped for {sources[key]})"
            merged[key] = value
            provenance[key] = sources[key]
    doc = nest({k: v for k, v in merged.items() if v is not None})
    tuning = from_mapping(Tuning, doc, source=str(config) if config is not None else "resolved tuning")
    return ResolvedTuning(tuning, provenance)
