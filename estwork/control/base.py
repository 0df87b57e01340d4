"""The Controller protocol and the values it reads."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from estwork.typing import FloatArray

__all__ = ["Command", "Controller", "Reference", "VehicleState"]


@dataclass(frozen=True, slots=True)
class VehicleState:
    """What a controller sees: true state in simulation, an estimate in closed loop.

    Attributes:
        p_wb: Position [m], shape (3,).
        v_wb: Velocity in the world [m/s], shape (3,).
        q_wb: Attitude (x, y, z, w).
        omega_b: Body rates [rad/s], shape (3,).
    """

    p_wb: FloatArray
    v_wb: FloatArray
    q_wb: FloatArray
    omega_b: FloatArray


@dataclass(frozen=True, slots=True)
class Reference:
    """Desired position [m], velocity [m/s], acceleration [m/s²] (world) and yaw [rad]."""

    p_w: FloatArray
    v_w: FloatArray
    a_w: FloatArray
    yaw_rad: float = 0.0


@dataclass(frozen=True, slots=True)
class Command:
    """A controller's output.

    Attributes:
        rotor_speeds_radps: Commanded rotor speeds, shape (n_rotors,).
        thrust_n: Collective thrust [N].
        roll_rad: Desired roll (NaN for controllers without one).
        pitch_rad: Desired pitch.
        yaw_rate_radps: Desired yaw rate.
    """

    rotor_speeds_radps: FloatArray
    thrust_n: float
    roll_rad: float = float("nan")
    pitch_rad: float = float("nan")
    yaw_rate_radps: float = float("nan")


class Controller(Protocol):
    """Anything that turns a state and a reference into rotor speeds at ``dt_s`` intervals."""

    def reset(self) -> None: ...

    def command(self, state: VehicleState, ref: Reference, dt_s: float) -> Command: ...
