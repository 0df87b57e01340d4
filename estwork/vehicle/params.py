"""The AscTec Firefly hexacopter as the EuRoC 2014 Challenge 3 simulator flies it (DESIGN §6).

Mass, inertia, rotor geometry and motor constants from RotorS ``firefly.xacro``
(see ``reference/systems.md`` §3–4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from estwork.config import require_non_negative, require_positive

__all__ = ["VehicleParams", "hover_rotor_speed"]


@dataclass(frozen=True, slots=True)
class VehicleParams:
    """AscTec Firefly hexacopter (RotorS ``firefly.xacro``).

    Rotor ``i`` sits at ``arm_length_m · (cos a_i, sin a_i, 0)`` in the body frame with
    ``a_i = rotor_angles_deg[i]`` and spins in ``rotor_directions[i]`` (+1 or −1).
    """

    mass_kg: float = 1.56779
    inertia_kgm2: tuple[float, float, float] = (0.0347563, 0.0458929, 0.0977)
    arm_length_m: float = 0.215
    rotor_angles_deg: tuple[float, ...] = (30.0, 90.0, 150.0, -150.0, -90.0, -30.0)
    rotor_directions: tuple[int, ...] = (1, -1, 1, -1, 1, -1)
    thrust_constant: float = 8.54858e-6
    """b in F = b ω² [N s²/rad²]."""
    moment_constant_m: float = 0.016
    """Drag torque per thrust, τ = 0.016 F (d = b · 0.016 = 1.3677e-7)."""
    motor_time_constant_up_s: float = 0.0125
    motor_time_constant_down_s: float = 0.025
    max_rotor_speed_radps: float = 838.0
    rotor_drag_coefficient: float = 8.06428e-5
    """Rotor drag per rotor speed and air-relative speed [N s/(rad m)]."""
    gravity_mps2: float = 9.81

    def __post_init__(self) -> None:
        require_positive(
            mass_kg=self.mass_kg,
            arm_length_m=self.arm_length_m,
            thrust_constant=self.thrust_constant,
            motor_time_constant_up_s=self.motor_time_constant_up_s,
            motor_time_constant_down_s=self.motor_time_constant_down_s,
            max_rotor_speed_radps=self.max_rotor_speed_radps,
            gravity_mps2=self.gravity_mps2,
        )
        require_non_negative(
            moment_constant_m=self.moment_constant_m, rotor_drag_coefficient=self.rotor_drag_coefficient
        )
        for i, v in enumerate(self.inertia_kgm2):
            require_positive(**{f"inertia_kgm2[{i}]": v})
        if len(self.rotor_angles_deg) != len(self.rotor_directions) or len(self.rotor_angles_deg) < 4:
            msg = "rotor_angles_deg and rotor_directions must have the same length (>= 4)"
            raise ValueError(msg)
        if any(d not in (-1, 1) for d in self.rotor_directions):
            msg = "rotor_directions must be +1 or -1"
            raise ValueError(msg)
        self._require_lift()

    def _require_lift(self) -> None:
        """Refuse a vehicle whose weight is more than its rotors can lift at their speed limit."""
        weight_n = self.mass_kg * self.gravity_mps2
        max_thrust_n = self.n_rotors * self.thrust_constant * self.max_rotor_speed_radps**2
        if weight_n > max_thrust_n:
            msg = (
                f"mass_kg = {self.mass_kg:g} needs {weight_n:.2f} N of thrust to hover, more than the "
                f"{max_thrust_n:.2f} N its {self.n_rotors} rotors give at max_rotor_speed_radps = "
                f"{self.max_rotor_speed_radps:g} (thrust_constant = {self.thrust_constant:g}): at most "
                f"{max_thrust_n / self.gravity_mps2:.3f} kg can fly; lower mass_kg or raise "
                "max_rotor_speed_radps or thrust_constant"
            )
            raise ValueError(msg)

    @property
    def n_rotors(self) -> int:
        """Number of rotors."""
        return len(self.rotor_angles_deg)


def hover_rotor_speed(vp: VehicleParams) -> float:
    """Rotor speed that holds the vehicle in hover, ``√(m g / (n b))`` [rad/s].

    Args:
        vp: Vehicle parameters.

    Returns:
        The common rotor speed [rad/s].
    """
    return math.sqrt(vp.mass_kg * vp.gravity_mps2 / (len(vp.rotor_angles_deg) * vp.thrust_constant))
