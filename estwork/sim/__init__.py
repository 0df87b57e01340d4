"""The EuRoC Challenge 3 simulator: Firefly hexacopter, contest sensors, wind (DESIGN §6)."""

from __future__ import annotations

from estwork.sim.params import ScenarioParams
from estwork.sim.scenario import SHIPPED, load_scenario

__all__ = ["SHIPPED", "ScenarioParams", "load_scenario", "simulate"]


def __getattr__(name: str) -> object:
    if name == "simulate":  # lazy: the controllers import the parameter modules of this package
        from estwork.sim.simulate import simulate

        return simulate
    raise AttributeError(name)
