"""Scenario files: TOML into :class:`~estwork.sim.params.ScenarioParams`.

The shipped scenarios live in ``estwork/sim/scenarios/``; ``load_scenario`` takes
their names (``t3_1_hover``, ``t3_2_wind``, ``t3_3_gust``, ``figure8``,
``step_climb``, ``two_sensors``: two pose sensors) or a path to a user's file.  Unknown
keys, missing values and impossible values are errors that name the key.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from estwork.config import from_mapping, read_toml
from estwork.errors import ConfigError
from estwork.sim.params import ScenarioParams

__all__ = ["SHIPPED", "load_scenario", "scenario_path"]

SHIPPED = ("t3_1_hover", "t3_2_wind", "t3_3_gust", "figure8", "step_climb", "two_sensors")


def scenario_path(name_or_path: str | Path) -> Path:
    """The TOML file of a shipped scenario name, or the given path."""
    text = str(name_or_path)
    if text in SHIPPED:
        return Path(str(files("estwork.sim") / "scenarios" / f"{text}.toml"))
    path = Path(text)
    if not path.is_file():
        msg = f"Scenario {text!r} is neither a shipped scenario {list(SHIPPED)} nor a file."
        raise ConfigError(msg)
    return path


def load_scenario(name_or_path: str | Path) -> ScenarioParams:
    """Read a scenario (shipped name or TOML path)."""
    path = scenario_path(name_or_path)
    return from_mapping(ScenarioParams, read_toml(path), source=str(path))
