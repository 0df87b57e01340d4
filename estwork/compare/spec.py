"""What a compare runs: logs, filters, strategies, tunings and a grid over tuning values.

A grid file is a TOML document shaped like a tuning file (:class:`~estwork.filters.tuning.Tuning`)
whose leaves are lists instead of single values: either the values themselves, or factors that
scale the value of the tuning each job starts from::

    [process]
    accel_noise_density_mps2_per_rthz = {scale = [0.5, 1, 2]}

    [measurement]
    position_std_m = [0.005, 0.01]

Every combination of the axes is one grid point; each point is applied to every log × tuning
file × filter × strategy.  Unknown keys, empty lists, repeated values, non-finite numbers and
factors that are not positive are :class:`~estwork.errors.ConfigError` naming the key and file.
"""

from __future__ import annotations

import dataclasses
import enum
import itertools
import math
import types
import typing
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from estwork.config import read_toml
from estwork.errors import ConfigError
from estwork.filters.tuning import Tuning
from estwork.io.log import Log

__all__ = [
    "CompareSpec",
    "Grid",
    "GridAxis",
    "GridMode",
    "GridValue",
    "LogSource",
    "ReplayOptions",
    "display_path",
    "load_grid",
    "parse_grid",
]

GridValue = float | int | bool | tuple[float, ...]
"""One value a grid axis takes (a tuple for array-valued tuning keys such as ``lever_arm_m``)."""


def display_path(path: Path) -> str:
    """A path as reports and tables show it: relative to the current folder when it lies below it."""
    absolute = Path(path).absolute()
    try:
        return str(absolute.relative_to(Path.cwd()))
    except ValueError:
        return str(absolute)


@dataclass(frozen=True, slots=True)
class LogSource:
    """A log and the options that select its streams (those of ``estwork replay``).

    Attributes:
        path: The log (any format ``estwork.io.load`` reads); made absolute so that
            worker processes and Dask workers find it.
        imu_topic: IMU topic, or None to find it by type.
        pose_topic: Pose topic or EuRoC stream, or None to find it by type.
        truth: Truth topic of the same log or a truth file, or None.
        pose_time_offset_s: Added to every pose stamp [s].
        cache: Whether loads may use the Parquet cache.
    """

    path: Path
    imu_topic: str | None = None
    pose_topic: str | None = None
    truth: str | None = None
    pose_time_offset_s: float = 0.0
    cache: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "path", Path(self.path).absolute())

    def __str__(self) -> str:
        """The log's path, as messages name it."""
        return str(self.path)

    def options(self) -> dict[str, Any]:
        """The stream options, as plain values (part of each job's identity)."""
        return {
            "imu_topic": self.imu_topic,
            "pose_topic": self.pose_topic,
            "truth": self.truth,
            "pose_time_offset_s": float(self.pose_time_offset_s),
        }

    def load(self, *, progress: bool = False) -> Log:
        """Load the log with these options.

        Raises:
            DataError: The log does not load (the message names it).
        """
        from estwork.io import load

        return load(
            self.path,
            imu_topic=self.imu_topic,
            pose_topic=self.pose_topic,
            truth=self.truth,
            pose_time_offset_s=self.pose_time_offset_s,
            cache=self.cache,
            progress=progress,
        )


@dataclass(frozen=True, slots=True)
class ReplayOptions:
    """Options every job of a compare replays with (those of ``estwork replay``).

    Attributes:
        init: ``truth``, ``data`` or None (the tuning's x0, else the data).
        gate: Enable the chi-square innovation gate.
        horizon_s: ``reprocess`` history [s].
        drop_tolerance_s: ``drop``: oldest lag still accepted [s].
        lever_arm_m: Sensor origin in the body ``p_bs`` [m], shape (3,); None takes the
            tuning's, else the log's.
        backend: Replay backend (``filterpy``, the reference).
    """

    init: str | None = None
    gate: bool = False
    horizon_s: float = 2.0
    drop_tolerance_s: float = 0.02
    lever_arm_m: tuple[float, float, float] | None = None
    backend: str = "filterpy"

    def __post_init__(self) -> None:
        if self.init not in (None, "truth", "data"):
            msg = f"init must be 'truth', 'data' or None, got {self.init!r}"
            raise ConfigError(msg)
        for name in ("horizon_s", "drop_tolerance_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                msg = f"{name} must be a positive number of seconds, got {value}"
                raise ConfigError(msg)


class GridMode(enum.Enum):
    """How a grid axis gives its values."""

    SET = "set"
    """The listed values replace the tuning's value."""
    SCALE = "scale"
    """The listed factors multiply the tuning's value."""


@dataclass(frozen=True, slots=True)
class GridAxis:
    """One tuning key and the values (or factors) it takes.

    Attributes:
        key: Dotted path of the key in a tuning (``process.accel_noise_density_mps2_per_rthz``).
        mode: Whether ``values`` are values or factors.
        values: What the key takes, in file order.
        source: The grid file, for messages.
    """

    key: str
    mode: GridMode
    values: tuple[GridValue, ...]
    source: str = ""

    @property
    def column(self) -> str:
        """Results column of the factor (scale axes) or value (set axes)."""
        return f"{self.key}.scale" if self.mode is GridMode.SCALE else self.key


@dataclass(frozen=True, slots=True)
class Grid:
    """Axes over tuning keys; their Cartesian product is the list of grid points.

    Attributes:
        axes: The axes, in file order.
        source: The grid file.
    """

    axes: tuple[GridAxis, ...] = ()
    source: str = ""

    def points(self) -> Iterator[tuple[tuple[GridAxis, GridValue], ...]]:
        """Every combination of one value per axis (one empty point for an empty grid)."""
        for combo in itertools.product(*(axis.values for axis in self.axes)):
            yield tuple(zip(self.axes, combo, strict=True))

    def __len__(self) -> int:
        return math.prod(len(axis.values) for axis in self.axes)


def _strip_optional(tp: Any) -> Any:
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1:
            return args[0]
    return tp


def _leaf_value(tp: Any, value: Any, key: str, source: str) -> GridValue:
    """One listed value, checked against the tuning field's type."""
    where = f"grid key {key!r} in {source!r}"
    if tp is bool:
        if not isinstance(value, bool):
            msg = f"{where}: values must be true or false, got {value!r}"
            raise ConfigError(msg)
        return value
    if tp in (float, int):
        if isinstance(value, bool) or not isinstance(value, int | float):
            msg = f"{where}: values must be numbers, got {value!r}"
            raise ConfigError(msg)
        if not math.isfinite(value):
            msg = f"{where}: values must be finite, got {value!r}"
            raise ConfigError(msg)
        if tp is int and not isinstance(value, int):
            msg = f"{where}: values must be integers, got {value!r}"
            raise ConfigError(msg)
        return value
    if typing.get_origin(tp) is tuple:
        if not isinstance(value, list):
            msg = f"{where}: each value must be an array of numbers, got {value!r}"
            raise ConfigError(msg)
        items: list[float] = []
        for v in value:
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                msg = f"{where}: array entries must be finite numbers, got {v!r}"
                raise ConfigError(msg)
            items.append(float(v))
        return tuple(items)
    msg = f"{where}: this key cannot be varied by a grid"
    raise ConfigError(msg)


def _axis(tp: Any, value: Any, key: str, source: str) -> GridAxis:
    where = f"grid key {key!r} in {source!r}"
    mode = GridMode.SET
    values = value
    if isinstance(value, Mapping):
        if set(value) != {"scale"}:
            msg = f"{where}: a table here must be {{scale = [factors]}}, got keys {sorted(value)}"
            raise ConfigError(msg)
        mode = GridMode.SCALE
        values = value["scale"]
    if not isinstance(values, list):
        msg = f"{where}: give a list of values or {{scale = [factors]}}, got {values!r}"
        raise ConfigError(msg)
    if not values:
        msg = f"{where}: the list is empty; give at least one value"
        raise ConfigError(msg)
    parsed: list[GridValue]
    if mode is GridMode.SCALE:
        if tp is not float and typing.get_origin(tp) is not tuple:
            msg = f"{where}: only real-valued keys can be scaled; list the values instead"
            raise ConfigError(msg)
        parsed = []
        for v in values:
            if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) and v > 0):
                msg = f"{where}: scale factors must be finite positive numbers, got {v!r}"
                raise ConfigError(msg)
            parsed.append(float(v))
    else:
        parsed = [_leaf_value(tp, v, key, source) for v in values]
    if len(set(parsed)) != len(parsed):
        msg = f"{where}: the list repeats a value: {values!r}"
        raise ConfigError(msg)
    return GridAxis(key, mode, tuple(parsed), source)


def _walk(cls: type[Any], doc: Mapping[str, Any], prefix: str, source: str) -> list[GridAxis]:
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    axes: list[GridAxis] = []
    for name, value in doc.items():
        key = f"{prefix}{name}"
        if name not in names:
            msg = f"unknown grid key {key!r} in {source!r}; valid keys here are {sorted(names)}"
            raise ConfigError(msg)
        tp = _strip_optional(hints[name])
        if dataclasses.is_dataclass(tp) and isinstance(tp, type):
            if not isinstance(value, Mapping):
                msg = f"grid key {key!r} in {source!r} must be a table of keys, got {value!r}"
                raise ConfigError(msg)
            axes.extend(_walk(tp, value, f"{key}.", source))
        else:
            axes.append(_axis(tp, value, key, source))
    return axes


def parse_grid(doc: Mapping[str, Any], *, source: str = "<grid>") -> Grid:
    """A grid from a parsed TOML document (see the module docstring).

    Args:
        doc: The parsed document, shaped like a tuning file.
        source: Its file name, for messages.

    Returns:
        The grid.

    Raises:
        ConfigError: Unknown key, empty list, repeated or non-finite value, bad factor,
            or a grid with no axis at all.
    """
    axes = _walk(Tuning, doc, "", source)
    if not axes:
        msg = f"grid file {source!r} names no tuning key; give e.g. [process] key = {{scale = [0.5, 1, 2]}}"
        raise ConfigError(msg)
    return Grid(tuple(axes), source)


def load_grid(path: str | Path) -> Grid:
    """Read a grid file (see the module docstring).

    Raises:
        ConfigError: The file is missing, not TOML, or not a valid grid.
    """
    return parse_grid(read_toml(path), source=str(path))


@dataclass(frozen=True, slots=True)
class CompareSpec:
    """Everything a compare runs.

    Attributes:
        logs: The logs, each with its stream options.
        filters: Filter names (``estwork.filters.names()``).
        strategies: Delay strategy names (``estwork.oosm.strategy_names()``).
        configs: Tuning TOML files; each job runs with one of them.  Empty: every filter
            runs with its own default tuning.
        grid: Variations of tuning values applied on top of each tuning, or None.
        options: Replay options shared by every job.
        command: The command line that asked for the compare (recorded in each run).
    """

    logs: tuple[LogSource, ...]
    filters: tuple[str, ...]
    strategies: tuple[str, ...]
    configs: tuple[Path, ...] = ()
    grid: Grid | None = None
    options: ReplayOptions = field(default_factory=ReplayOptions)
    command: str = ""

    def inputs(self) -> list[Path]:
        """Every path the compare reads (an output must stay outside them)."""
        paths = [log.path for log in self.logs] + list(self.configs)
        paths += [Path(log.truth) for log in self.logs if log.truth and Path(log.truth).exists()]
        if self.grid is not None and self.grid.source:
            paths.append(Path(self.grid.source))
        return paths

    def validate(self) -> None:
        """Check the names and lists before anything runs.

        Raises:
            ConfigError: An empty or repeated list entry.
            FilterError: An unknown filter (the message lists the valid ones).
            OosmError: An unknown strategy (the message lists the valid ones).
        """
        from estwork.filters import make_filter, names
        from estwork.oosm import pick_options

        for what, items in (("logs", self.logs), ("filters", self.filters), ("strategies", self.strategies)):
            _nonempty_unique(what, items)
        _nonempty_unique("configs", self.configs, allow_empty=True)
        for name in self.filters:
            if name not in names():
                make_filter(name)  # raises with the valid names
        for name in self.strategies:
            pick_options(name, {})  # raises with the valid names


def _nonempty_unique(what: str, items: Sequence[object], *, allow_empty: bool = False) -> None:
    if not items and not allow_empty:
        msg = f"a compare needs at least one of {what}"
        raise ConfigError(msg)
    seen: set[object] = set()
    for item in items:
        if item in seen:
            msg = f"{what} lists {item!s} twice"
            raise ConfigError(msg)
        seen.add(item)
