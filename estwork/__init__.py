"""estwork: a state-estimation workbench for multirotors.

Replay recorded or simulated IMU and pose logs (ROS 1/2 bags, EuRoC, CSV)
through interchangeable Kalman filters, handle delayed pose measurements,
and compare the results.

``Log``, ``load`` and ``save`` are imported from :mod:`estwork.io` on first use, so
``import estwork`` (and the ``estwork --help`` that needs only the version) stays free
of pandas.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from estwork.errors import DataError, EstworkError

if TYPE_CHECKING:
    from estwork.io import Log, load, save

__all__ = ["DataError", "EstworkError", "Log", "__version__", "load", "save"]

__version__ = "0.1.0"

_FROM_IO = frozenset({"Log", "load", "save"})


def __getattr__(name: str) -> object:
    """``estwork.Log``, ``estwork.load`` and ``estwork.save``, from :mod:`estwork.io` on first use."""
    if name in _FROM_IO:
        from estwork import io

        value = getattr(io, name)
        globals()[name] = value
        return value
    msg = f"module 'estwork' has no attribute {name!r}"
    raise AttributeError(msg)
