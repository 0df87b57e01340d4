"""Controller gains as a frozen dataclass (the ``[controller]`` table of a scenario TOML)."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from estwork.config import require_positive

__all__ = ["ControllerParams"]


@dataclass(frozen=True, slots=True)
class ControllerParams:
    """Gains of the seed's controllers (slide names in the docstrings of :mod:`estwork.control`).

    Position/altitude integral backstepping: ``c_*`` (position error gain c), ``c_*dot``
    (speed error gain c_dot), ``lambda_*`` (integral gain λ).  Geometric attitude
    controller: ``attitude_gain`` (K_p) and ``angular_rate_gain`` (K_d), divided by the
    inertia.  ``yaw_gain`` turns the yaw error into the yaw-rate command.  Every gain is a
    finite number (a NaN gain would turn the first command into a NaN attitude).
    """

    kind: str = "backstepping"
    c_x: float = 3.0
    c_xdot: float = 3.0
    lambda_x: float = 2.0
    c_y: float = 3.0
    c_ydot: float = 3.0
    lambda_y: float = 2.0
    c_z: float = 3.0
    c_zdot: float = 3.0
    lambda_z: float = 2.0
    attitude_gain: tuple[float, float, float] = (3.0, 3.0, 0.035)
    angular_rate_gain: tuple[float, float, float] = (0.52, 0.52, 0.025)
    yaw_gain: float = 1.0
    max_tilt_rad: float = 0.5
    lee_position_gain: tuple[float, float, float] = (6.0, 6.0, 6.0)
    lee_velocity_gain: tuple[float, float, float] = (4.7, 4.7, 4.7)
    rate_hz: float = 100.0

    def __post_init__(self) -> None:
        if self.kind not in ("backstepping", "lee"):
            msg = f"controller kind must be backstepping or lee, got {self.kind!r}"
            raise ValueError(msg)
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, float):
                _require_finite(f.name, value)
            elif isinstance(value, tuple):
                for i, v in enumerate(value):
                    _require_finite(f"{f.name}[{i}]", v)
        require_positive(rate_hz=self.rate_hz, max_tilt_rad=self.max_tilt_rad)


def _require_finite(name: str, value: float) -> None:
    """Raise ValueError naming ``name`` when ``value`` is NaN or infinite."""
    if not math.isfinite(value):
        msg = f"{name} must be a finite number, got {value}"
        raise ValueError(msg)
