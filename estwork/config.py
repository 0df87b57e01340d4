"""TOML files into frozen dataclasses.

A configuration class is a ``@dataclass(frozen=True)`` whose fields are floats,
ints, strings, bools, tuples of those, enums or nested configuration classes.
:func:`from_mapping` builds one from a parsed TOML table and rejects unknown,
missing and mistyped keys with a :class:`~estwork.errors.ConfigError` that names
the dotted key path and the file.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import sys
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

from estwork.errors import ConfigError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = [
    "dump_toml",
    "from_mapping",
    "load_config",
    "read_toml",
    "require_non_negative",
    "require_positive",
    "to_mapping",
]

T = TypeVar("T")


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file.

    Args:
        path: File to read.

    Returns:
        The parsed document.

    Raises:
        ConfigError: The file is missing or is not valid TOML.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
        if data.startswith(b"\xef\xbb\xbf"):  # a UTF-8 byte-order mark, as some editors save
            data = data[3:]
        return tomllib.loads(data.decode("utf-8"))
    except FileNotFoundError:
        msg = f"Config file {str(path)!r} does not exist; check the path."
        raise ConfigError(msg) from None
    except IsADirectoryError:
        msg = f"Config file {str(path)!r} is a folder; give a TOML file."
        raise ConfigError(msg) from None
    except UnicodeDecodeError as err:  # a bag, an image or UTF-16 text
        msg = f"Config file {str(path)!r} is not UTF-8 text (byte {err.start}); give a TOML file."
        raise ConfigError(msg) from None
    except OSError as err:
        msg = f"Config file {str(path)!r} cannot be read: {err.strerror or err}."
        raise ConfigError(msg) from None
    except tomllib.TOMLDecodeError as err:
        msg = f"Config file {str(path)!r} is not valid TOML: {err}"
        raise ConfigError(msg) from None


def load_config(path: str | Path, cls: type[T]) -> T:
    """Read a TOML file into the configuration dataclass ``cls``.

    Args:
        path: TOML file.
        cls: Frozen dataclass type to build.

    Returns:
        The configuration.

    Raises:
        ConfigError: Unknown, missing or mistyped key (the message names its path).
    """
    return from_mapping(cls, read_toml(path), source=str(path))


def _where(source: str | None) -> str:
    return f" in {source!r}" if source else ""


def _convert(tp: Any, value: Any, key: str, source: str | None) -> Any:
    origin = typing.get_origin(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        errors: list[str] = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _convert(arg, value, key, source)
            except ConfigError as err:
                errors.append(str(err))
        raise ConfigError(errors[0] if errors else f"Bad value for {key!r}{_where(source)}")
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if not isinstance(value, Mapping):
            msg = f"Key {key!r}{_where(source)} must be a table, got {value!r}."
            raise ConfigError(msg)
        return from_mapping(tp, value, source=source, prefix=key)
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list | tuple):
            msg = f"Key {key!r}{_where(source)} must be an array, got {value!r}."
            raise ConfigError(msg)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{key}[{i}]", source) for i, v in enumerate(value))
        if len(args) != len(value):
            msg = f"Key {key!r}{_where(source)} must have {len(args)} elements, got {len(value)}."
            raise ConfigError(msg)
        return tuple(
            _convert(a, v, f"{key}[{i}]", source) for i, (a, v) in enumerate(zip(args, value, strict=False))
        )
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        try:
            return tp(value)
        except ValueError:
            names = sorted(str(m.value) for m in tp)
            msg = f"Key {key!r}{_where(source)} is {value!r}; choose one of {names}."
            raise ConfigError(msg) from None
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            msg = f"Key {key!r}{_where(source)} must be a number, got {value!r}."
            raise ConfigError(msg)
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            msg = f"Key {key!r}{_where(source)} must be an integer, got {value!r}."
            raise ConfigError(msg)
        return value
    if tp is bool:
        if not isinstance(value, bool):
            msg = f"Key {key!r}{_where(source)} must be true or false, got {value!r}."
            raise ConfigError(msg)
        return value
    if tp is str:
        if not isinstance(value, str):
            msg = f"Key {key!r}{_where(source)} must be a string, got {value!r}."
            raise ConfigError(msg)
        return value
    msg = f"Unsupported config field type {tp!r} for {key!r}"
    raise TypeError(msg)


def from_mapping(cls: type[T], data: Mapping[str, Any], *, source: str | None = None, prefix: str = "") -> T:
    """Build the frozen dataclass ``cls`` from a mapping, checking every key.

    Fields with defaults may be omitted; fields without must be present.

    Args:
        cls: Dataclass type.
        data: Parsed TOML table.
        source: File name for messages.
        prefix: Dotted path of ``data`` inside the file, for messages.

    Returns:
        The instance.

    Raises:
        ConfigError: Unknown, missing or mistyped key.
    """
    if not (dataclasses.is_dataclass(cls) and isinstance(cls, type)):
        msg = f"{cls!r} is not a dataclass type"
        raise TypeError(msg)
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    dotted = (lambda k: f"{prefix}.{k}") if prefix else (lambda k: k)
    unknown = sorted(set(data) - set(fields))
    if unknown:
        msg = f"Unknown key {dotted(unknown[0])!r}{_where(source)}; valid keys here are {sorted(fields)}."
        raise ConfigError(msg)
    kwargs: dict[str, Any] = {}
    for name, field in fields.items():
        if name not in data:
            if field.default is dataclasses.MISSING and field.default_factory is dataclasses.MISSING:
                msg = f"Missing key {dotted(name)!r}{_where(source)}; it has no default."
                raise ConfigError(msg)
            continue
        kwargs[name] = _convert(hints[name], data[name], dotted(name), source)
    try:
        return cls(**kwargs)
    except (ValueError, TypeError) as err:
        where = f" under {prefix!r}" if prefix else ""
        msg = f"Invalid configuration{where}{_where(source)}: {err}"
        raise ConfigError(msg) from None


def to_mapping(obj: Any) -> dict[str, Any]:
    """Turn a configuration dataclass back into TOML-ready nested dicts.

    Args:
        obj: Dataclass instance.

    Returns:
        Nested dict with tuples as lists and enums as their values.
    """

    def plain(value: Any) -> Any:
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
        if isinstance(value, enum.Enum):
            return value.value
        if isinstance(value, tuple | list):
            return [plain(v) for v in value]
        return value

    result = plain(obj)
    if not isinstance(result, dict):
        msg = f"{obj!r} is not a dataclass instance"
        raise TypeError(msg)
    return result


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(float(value)) if isinstance(value, float) else str(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):  # an inline table (an array of tables is written as a list of them)
        items = [f"{_toml_key(str(k))} = {_toml_value(v)}" for k, v in value.items() if v is not None]
        return "{" + ", ".join(items) + "}"
    msg = f"cannot write {value!r} to TOML"
    raise TypeError(msg)


def _toml_key(key: str) -> str:
    """A bare key where TOML allows one, else a quoted key (``"process.x.scale"`` stays one key)."""
    if key and all(c.isascii() and (c.isalnum() or c in "_-") for c in key):
        return key
    return _toml_value(key)


def dump_toml(doc: dict[str, Any]) -> str:
    """Nested dicts of scalars, strings and lists as TOML text (None values are left out)."""
    lines: list[str] = []

    def table(d: dict[str, Any], prefix: str) -> None:
        scalars = {k: v for k, v in d.items() if not isinstance(v, dict) and v is not None}
        tables = {k: v for k, v in d.items() if isinstance(v, dict)}
        if prefix and (scalars or not tables):
            lines.append(f"[{prefix}]")
        for k, v in scalars.items():
            lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
        if scalars:
            lines.append("")
        for k, v in tables.items():
            table(v, f"{prefix}.{_toml_key(k)}" if prefix else _toml_key(k))

    table(doc, "")
    return "\n".join(lines).rstrip() + "\n"


def require_positive(**values: float) -> None:
    """Check that each named value is finite and > 0 (for ``__post_init__`` of config classes).

    Args:
        **values: Field name to value.

    Raises:
        ValueError: Naming the first field that is not positive, and its value.
    """
    for name, value in values.items():
        if not (value > 0 and math.isfinite(value)):
            msg = f"{name} must be positive, got {value}"
            raise ValueError(msg)


def require_non_negative(**values: float) -> None:
    """Check that each named value is finite and >= 0 (for ``__post_init__`` of config classes).

    Args:
        **values: Field name to value.

    Raises:
        ValueError: Naming the first field that is negative or not finite, and its value.
    """
    for name, value in values.items():
        if not (value >= 0 and math.isfinite(value)):
            msg = f"{name} must be >= 0, got {value}"
            raise ValueError(msg)
