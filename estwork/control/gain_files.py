"""Controller gain files: TOML into :class:`ControlGains`, read like the scenario files.

A gain file has two tables, both optional (missing keys keep the seed's defaults)::

    [controller]     # ControllerParams: c_x … lambda_z, attitude_gain, angular_rate_gain, yaw_gain
    [imu_attitude]   # ImuAttitudeParams: the attitude loop's IMU prefilter
    [position_input] # PositionInputParams: the position loop's input low-pass

The shipped files live in ``estwork/control/gains/`` and are found by name: ``t3_1_hover``,
``t3_2_wind``, ``t3_3_gust`` (tuned with the position loop on truth), ``<task>_ekf_reprocess``
(tuned with the position loop on the ``ekf`` filter behind ``reprocess``), and ``seed`` (the
seed's gains on the raw IMU).  ``bench/search_gains.py`` documents how they were found, and
``bench/results/`` holds its tables.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib.resources import files
from pathlib import Path

from estwork.config import from_mapping, read_toml
from estwork.control.imu_attitude import ImuAttitudeParams
from estwork.control.input_filter import PositionInputParams
from estwork.control.params import ControllerParams
from estwork.errors import ConfigError

__all__ = ["SHIPPED_GAINS", "ControlGains", "gains_path", "load_gains"]

SHIPPED_GAINS = (
    "seed",
    "t3_1_hover",
    "t3_2_wind",
    "t3_3_gust",
    "t3_1_hover_ekf_reprocess",
    "t3_3_gust_ekf_reprocess",
)


@dataclass(frozen=True, slots=True)
class ControlGains:
    """Everything the closed loop's controller is tuned by.

    Attributes:
        controller: Backstepping and attitude gains.
        imu_attitude: The attitude loop's IMU prefilter.
        position_input: The position loop's input low-pass.
    """

    controller: ControllerParams = field(default_factory=ControllerParams)
    imu_attitude: ImuAttitudeParams = field(default_factory=ImuAttitudeParams)
    position_input: PositionInputParams = field(default_factory=PositionInputParams)


def gains_path(name_or_path: str | Path) -> Path:
    """The TOML file of a shipped gain set's name, or the given path.

    Raises:
        ConfigError: Neither a shipped name nor a file.
    """
    text = str(name_or_path)
    if text in SHIPPED_GAINS:
        return Path(str(files("estwork.control") / "gains" / f"{text}.toml"))
    path = Path(text)
    if not path.is_file():
        msg = f"Gain file {text!r} is neither a shipped gain set {list(SHIPPED_GAINS)} nor a file."
        raise ConfigError(msg)
    return path


def load_gains(name_or_path: str | Path) -> ControlGains:
    """Read a gain file (shipped name or TOML path); unknown keys are errors naming the key."""
    path = gains_path(name_or_path)
    return from_mapping(ControlGains, read_toml(path), source=str(path))
