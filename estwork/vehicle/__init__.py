"""The vehicle model both the controllers and the simulator need: the Firefly and its rotors.

:mod:`estwork.vehicle.params` holds the airframe, rotor and motor constants;
:mod:`estwork.vehicle.allocation` the hexacopter allocation matrix and its
pseudo-inverse.  Nothing here imports :mod:`estwork.control` or :mod:`estwork.sim`.
"""

from __future__ import annotations

from estwork.vehicle.allocation import Allocator, allocation_matrix
from estwork.vehicle.params import VehicleParams, hover_rotor_speed

__all__ = ["Allocator", "VehicleParams", "allocation_matrix", "hover_rotor_speed"]
