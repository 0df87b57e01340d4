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

import warnings
from dataclasses import replace
from importlib.resources import files
from pathlib import Path
from typing import TYPE_CHECKING, Any

from estwork.config import from_mapping, read_toml, to_mapping
from estwork.errors import ConfigError, DataError, ScenarioWarning
from estwork.sim.params import ScenarioParams

if TYPE_CHECKING:
    from estwork.io.log import Log

__all__ = [
    "SCENARIO_META_KEY",
    "SHIPPED",
    "TASK_FREE_KEYS",
    "load_scenario",
    "scenario_of_log",
    "scenario_path",
    "task_difference",
    "warn_unfelt_wind",
]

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


TASK_FREE_KEYS = frozenset({"seed", "controller"})
"""Top-level scenario keys a flight may change and still fly its contest task: the noise seed
and the controller (the contestant's part)."""


def _flat(doc: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in doc.items():
        if isinstance(value, dict):
            out |= _flat(value, f"{prefix}{key}.")
        else:
            out[f"{prefix}{key}"] = value
    return out


def task_difference(sc: ScenarioParams) -> str | None:
    """How ``sc`` differs from the shipped scenario of its name, beyond :data:`TASK_FREE_KEYS`.

    Args:
        sc: A scenario to fly, named after a shipped one (``t3_3_gust``).

    Returns:
        None when ``sc`` flies that shipped scenario (or its name is none); else the first
        differing key with both values (``duration_s 39, the task's 70``) and how many more differ.
    """
    if sc.name not in SHIPPED:
        return None
    flown = _flat({k: v for k, v in to_mapping(sc).items() if k not in TASK_FREE_KEYS})
    task = _flat({k: v for k, v in to_mapping(load_scenario(sc.name)).items() if k not in TASK_FREE_KEYS})
    keys = sorted(set(flown) | set(task), key=lambda k: (k != "duration_s", k))
    differ = [k for k in keys if flown.get(k) != task.get(k)]
    if not differ:
        return None
    first = differ[0]
    more = f" and {len(differ) - 1} more" if len(differ) > 1 else ""
    return f"{first} {_shown(flown.get(first))}, the task's {_shown(task.get(first))}{more}"


def _shown(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def warn_unfelt_wind(sc: ScenarioParams) -> None:
    """Warn (:class:`~estwork.errors.ScenarioWarning`) when the gust starts at or after the flight's end.

    Such a gust never blows: the flight is still air where the scenario asks for wind.
    """
    w = sc.wind
    if w.gust_force_n > 0 and w.gust_duration_s > 0 and w.gust_start_s >= sc.duration_s:
        msg = (
            f"[wind] gust_start_s = {w.gust_start_s:g} s of scenario {sc.name!r} is at or after the end of "
            f"its {sc.duration_s:g} s flight: the gust never blows; start it earlier or fly longer "
            "(duration_s, --duration)"
        )
        warnings.warn(msg, ScenarioWarning, stacklevel=2)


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
