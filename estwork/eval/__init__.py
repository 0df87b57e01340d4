"""Metrics of estimates against truth (DESIGN §8), computed after the replay from what it recorded."""

from __future__ import annotations

from estwork.eval.consistency import nees_pv, with_nees
from estwork.eval.metrics import chi2_band, metrics, umeyama

__all__ = ["chi2_band", "metrics", "nees_pv", "umeyama", "with_nees"]
