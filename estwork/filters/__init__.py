"""Interchangeable filters on filterpy, chosen by name (DESIGN §3)."""

from __future__ import annotations

from estwork.filters.base import (
    Estimate,
    Filter,
    ImuSample,
    Innovation,
    LinearizedFilter,
    Measurement,
    Snapshot,
)
from estwork.filters.registry import default_tuning, make_filter, names, register_filter
from estwork.filters.tuning import Tuning, load_tuning

__all__ = [
    "Estimate",
    "Filter",
    "ImuSample",
    "Innovation",
    "LinearizedFilter",
    "Measurement",
    "Snapshot",
    "Tuning",
    "default_tuning",
    "load_tuning",
    "make_filter",
    "names",
    "register_filter",
]
