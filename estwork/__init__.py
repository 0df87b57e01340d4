"""estwork: a state-estimation workbench for multirotors.

Replay recorded or simulated IMU and pose logs (ROS 1/2 bags, EuRoC, CSV)
through interchangeable Kalman filters, handle delayed pose measurements,
and compare the results.
"""

from __future__ import annotations

from estwork.errors import DataError, EstworkError
from estwork.io import Log, load, save

__all__ = ["DataError", "EstworkError", "Log", "__version__", "load", "save"]

__version__ = "0.1.0"
