"""Controllers for the simulated hexacopter (DESIGN §7)."""

from __future__ import annotations

from estwork.control.backstepping import BacksteppingController
from estwork.control.base import Command, Controller, Reference, VehicleState
from estwork.control.lee import LeeController
from estwork.sim.params import ControllerParams, VehicleParams

__all__ = [
    "BacksteppingController",
    "Command",
    "Controller",
    "LeeController",
    "Reference",
    "VehicleState",
    "make_controller",
]


def make_controller(gains: ControllerParams, vehicle: VehicleParams) -> Controller:
    """The controller the scenario names (``backstepping`` or ``lee``)."""
    if gains.kind == "lee":
        return LeeController(gains, vehicle)
    return BacksteppingController(gains, vehicle)
