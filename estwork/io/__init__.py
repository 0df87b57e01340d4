"""Logs in and out: ROS 1/2 bags, MCAP, EuRoC, TUM, canonical CSV/Parquet.

Public entry points: :func:`load`, :func:`save`, :func:`inventory` and the
:class:`Log` data model.

They are imported from their modules on first use (PEP 562), so that
``import estwork.io.cache`` or ``estwork.io.inventory`` does not import pandas
and the decoders: ``estwork info`` on a cached log needs neither.  The package
attributes ``load``, ``save`` and ``inventory`` are the functions, never the
modules of the same name, whichever is imported first.
"""

from __future__ import annotations

import sys
import types
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from estwork.io.inventory import Inventory, StreamInfo, inventory
    from estwork.io.load import load, read_truth_file
    from estwork.io.log import Log, LogMeta
    from estwork.io.save import SAVE_FORMATS, save

__all__ = [
    "SAVE_FORMATS",
    "Inventory",
    "Log",
    "LogMeta",
    "StreamInfo",
    "inventory",
    "load",
    "read_truth_file",
    "save",
]

_HOMES: dict[str, str] = {
    "SAVE_FORMATS": "estwork.io.save",
    "Inventory": "estwork.io.streaminfo",
    "Log": "estwork.io.log",
    "LogMeta": "estwork.io.log",
    "StreamInfo": "estwork.io.streaminfo",
    "inventory": "estwork.io.inventory",
    "load": "estwork.io.load",
    "read_truth_file": "estwork.io.load",
    "save": "estwork.io.save",
}
"""Public name -> the module that defines it."""


def __getattr__(name: str) -> object:
    """A public name, from its module imported on first use."""
    home = _HOMES.get(name)
    if home is None:
        msg = f"module {__name__!r} has no attribute {name!r}"
        raise AttributeError(msg)
    __import__(home)  # the import statement's machinery, so that ``python -X importtime`` lists it
    value: object = getattr(sys.modules[home], name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})


class _Package(types.ModuleType):
    """``estwork.io``: importing a submodule that shares a public function's name keeps the function."""

    def __setattr__(self, name: str, value: object) -> None:
        if isinstance(value, types.ModuleType) and _HOMES.get(name) == value.__name__:
            return  # the import system binding estwork.io.load etc.: the function stays the attribute
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
