"""Reports of runs: figure functions drawing into a given matplotlib axis (DESIGN §9)."""

from __future__ import annotations
