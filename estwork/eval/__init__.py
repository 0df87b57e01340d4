"""Metrics of estimates against truth (DESIGN §8)."""

from __future__ import annotations

from estwork.eval.metrics import chi2_band, metrics, umeyama

__all__ = ["chi2_band", "metrics", "umeyama"]
