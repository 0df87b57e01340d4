"""The tunable noise values and their log-parameterisation.

Each parameter is one positive field of the tuning, named by a short name
(``accel_noise``) or its dotted field path (``process.accel_noise_density_mps2_per_rthz``).
The optimiser works on ``θ = log(value)``, so every value stays positive and a step
of θ is a multiplicative change.  Setting a process density removes the per-step
variance of its block (which would override it); setting a measurement std turns
off the message covariances (the fitted value is used instead).  ``stamp_jitter`` (the
σ of the pose stamps' error, :class:`~estwork.filters.tuning.MeasurementTuning`) starts
at 0 in the defaults: give it a positive start with ``--config``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from estwork.errors import ConfigError
from estwork.filters.tuning import Tuning
from estwork.replay.sources import STEP_VAR_OF_DENSITY
from estwork.typing import FloatArray

__all__ = ["PARAMETERS", "apply_params", "default_params", "param_values", "parse_params"]

PARAMETERS: dict[str, str] = {
    "accel_noise": "process.accel_noise_density_mps2_per_rthz",
    "gyro_noise": "process.gyro_noise_density_radps_per_rthz",
    "accel_bias_rw": "process.accel_bias_rw_mps3_per_rthz",
    "gyro_bias_rw": "process.gyro_bias_rw_radps2_per_rthz",
    "lever_arm_rw": "process.lever_arm_rw_m_per_rthz",
    "position_std": "measurement.position_std_m",
    "orientation_std": "measurement.orientation_std_rad",
    "stamp_jitter": "measurement.stamp_jitter_s",
}
"""Short name → dotted tuning field of every tunable value."""

_DEFAULTS: dict[str, tuple[str, ...]] = {
    "ekf": ("accel_noise", "accel_bias_rw", "position_std"),
    "ukf": ("accel_noise", "accel_bias_rw", "position_std"),
    "ekf-nobias": ("accel_noise", "position_std"),
    "ekf-lever": ("accel_noise", "accel_bias_rw", "position_std"),
    "eskf": ("accel_noise", "gyro_noise", "accel_bias_rw", "gyro_bias_rw"),
    "ukf-eskf": ("accel_noise", "gyro_noise", "accel_bias_rw", "gyro_bias_rw"),
}


_STD_FIELDS = frozenset({"position_std_m", "orientation_std_rad"})
"""Measurement fields whose fitted value replaces the message covariances."""


def default_params(filter_name: str) -> tuple[str, ...]:
    """The parameters ``tune`` fits when ``--params`` is not given.

    The process densities the filter has (and, for the position-only filters, the pose noise).
    """
    return _DEFAULTS.get(filter_name, ("accel_noise", "accel_bias_rw", "position_std"))


def parse_params(text: str | Sequence[str]) -> tuple[str, ...]:
    """Parameter names from ``a,b,c`` (short names or dotted field paths), as short names.

    Raises:
        ConfigError: A name is not tunable (the message lists the valid names).
    """
    items = [t.strip() for t in text.split(",")] if isinstance(text, str) else list(text)
    by_path = {v: k for k, v in PARAMETERS.items()}
    out: list[str] = []
    for item in items:
        if not item:
            continue
        name = item if item in PARAMETERS else by_path.get(item, by_path.get(f"process.{item}", ""))
        if not name:
            name = by_path.get(f"measurement.{item}", "")
        if not name:
            msg = f"--params: unknown parameter {item!r}; choose from {sorted(PARAMETERS)}"
            raise ConfigError(msg)
        if name not in out:
            out.append(name)
    if not out:
        msg = f"--params names no parameter; choose from {sorted(PARAMETERS)}"
        raise ConfigError(msg)
    return tuple(out)


def _field(name: str) -> tuple[str, str]:
    table, field = PARAMETERS[name].split(".")
    return table, field


def param_values(tuning: Tuning, names: Sequence[str]) -> FloatArray:
    """The current values of ``names`` in ``tuning``, shape (n,), in the fields' units."""
    out = []
    for name in names:
        table, field = _field(name)
        out.append(float(getattr(getattr(tuning, table), field)))
    return np.asarray(out, dtype=np.float64)


def apply_params(tuning: Tuning, names: Sequence[str], theta: FloatArray) -> Tuning:
    """A copy of ``tuning`` with ``names`` set to ``exp(theta)``.

    Args:
        tuning: The starting tuning.
        names: Short parameter names.
        theta: Log-values, shape (n,).

    Returns:
        The tuning, with the overriding step variances of the set densities removed and,
        when a measurement std is set, the message covariances turned off.
    """
    proc: dict[str, float | None] = {}
    meas: dict[str, float | bool] = {}
    for name, t in zip(names, np.asarray(theta, dtype=np.float64), strict=True):
        table, field = _field(name)
        value = math.exp(float(t))
        if table == "process":
            proc[field] = value
            for step in STEP_VAR_OF_DENSITY.get(field, ()):
                proc[step] = None
        else:
            meas[field] = value
            if field in _STD_FIELDS:
                meas["use_message_covariance"] = False
    return replace(
        tuning,
        process=replace(tuning.process, **proc),  # type: ignore[arg-type]
        measurement=replace(tuning.measurement, **meas),  # type: ignore[arg-type]
    )
