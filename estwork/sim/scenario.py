"""Scenario files: TOML into :class:`~estwork.sim.params.ScenarioParams`.

The shipped scenarios live in ``estwork/sim/scenarios/``; ``load_scenario`` takes
their names (``t3_1_hover``, ``t3_2_wind``, ``t3_3_gust``, ``figure8``,
``step_climb``, ``two_sensors``: two pose sensors) or a path to a user's file.  Unknown
keys, missing values and impossible values are errors that name the key.

A simulated log records its whole scenario in ``meta.extra[SCENARIO_META_KEY]`` (kept by the
formats that keep metadata: Log folders, a flight's ``log/``); :func:`scenario_of_log` reads
it back, so that ``estwork fly --from LOG`` re-flies the same reference and wind.
"""

from __future__ import annotations

from dataclasses import replace
from importlib.resources import files
from pathlib import Path
from typing import TYPE_CHECKING

from estwork.config import from_mapping, read_toml
from estwork.errors import ConfigError, DataError
from estwork.sim.params import ScenarioParams

if TYPE_CHECKING:
    from estwork.io.log import Log

__all__ = ["SCENARIO_META_KEY", "SHIPPED", "load_scenario", "scenario_of_log", "scenario_path"]

SCENARIO_META_KEY = "scenario_params"
"""Key of ``LogMeta.extra`` holding a simulated log's scenario (the mapping of its TOML)."""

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


def scenario_of_log(log: Log, source: str) -> ScenarioParams:
    """The scenario a simulated log was flown in: its reference, wind, duration and seed.

    Args:
        log: A log written by the simulator (``estwork simulate``, ``estwork fly``).
        source: The log's path, for messages.

    Returns:
        The recorded scenario; for a log that names only a shipped scenario and its seed
        (written before the whole scenario was recorded), that shipped scenario with the seed.

    Raises:
        DataError: The log records no scenario (a real flight, or a format that keeps no
            metadata such as a bag).
    """
    extra = log.meta.extra
    params = extra.get(SCENARIO_META_KEY)
    if isinstance(params, dict):
        try:
            return from_mapping(ScenarioParams, params, source=f"{source} (recorded scenario)")
        except ConfigError as err:
            msg = f"the scenario recorded in {source} does not load: {err}"
            raise DataError(msg) from None
    name, seed = extra.get("scenario"), extra.get("seed")
    if isinstance(name, str) and name in SHIPPED:
        sc = load_scenario(name)
        return replace(sc, seed=seed) if isinstance(seed, int) else sc
    msg = (
        f"{source} records no scenario (no reference or wind to re-fly): --from takes a flight folder "
        "of `estwork fly` or a log `estwork simulate` wrote as a Log folder (--format parquet); "
        "for any other log, fly a SCENARIO"
    )
    raise DataError(msg)
