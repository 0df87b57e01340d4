"""Logs in and out: ROS 1/2 bags, MCAP, EuRoC, TUM, canonical CSV/Parquet.

Public entry points: :func:`load`, :func:`save`, :func:`inventory` and the
:class:`Log` data model.
"""

from __future__ import annotations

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
