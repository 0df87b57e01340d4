"""The EuRoC Challenge 3 simulator: Firefly hexacopter, contest sensors, wind (DESIGN §6)."""

from __future__ import annotations

from estwork.sim.params import ScenarioParams
from estwork.sim.scenario import SHIPPED, load_scenario
from estwork.sim.simulate import SimResult, simulate

__all__ = ["SHIPPED", "ScenarioParams", "SimResult", "load_scenario", "simulate"]
