"""Controllers for the simulated hexacopter (DESIGN §7)."""

from __future__ import annotations

from estwork.control.backstepping import BacksteppingController
from estwork.control.base import Command, Controller, Reference, VehicleState
from estwork.control.lee import LeeController
from estwork.control.params import ControllerParams
from estwork.vehicle.params import VehicleParams

__all__ = [
    "BacksteppingController",
    "Command",
    "Controller",
    "ControllerParams",
    "LeeController",
    "Reference",
    "VehicleState",
    "make_controller",
]


def make_controller(gains: ControllerParams, vehicle: VehicleParams) -> Controller:
    """The controller the scenario names.

    Args:
        gains: Controller gains; ``gains.kind`` is ``backstepping`` or ``lee``.
        vehicle: The vehicle flown (mass, inertia, allocation).

    Returns:
        A fresh controller.
    """
    if gains.kind == "lee":
        return LeeController(gains, vehicle)
    return BacksteppingController(gains, vehicle)
