"""Named blocks of a filter's state and covariance: what everything outside a filter asks by name.

A filter exports ``blocks`` (slices of ``Estimate.x``) and ``cov_blocks`` (rows of
``Estimate.P``) keyed by the block names below; ``replay.init``, the strategies and
``eval`` look a block up by name instead of guessing it from state names.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

__all__ = [
    "ACCEL_BIAS",
    "ATTITUDE",
    "BLOCK_NAMES",
    "GYRO_BIAS",
    "LEVER_ARM",
    "POSITION",
    "VELOCITY",
    "Layout",
    "cov_layout",
    "layout_from_names",
    "state_layout",
]

POSITION = "position"
"""``p_wb`` [m], entries ``px py pz``."""
VELOCITY = "velocity"
"""``v_wb`` [m/s], entries ``vx vy vz``."""
ATTITUDE = "attitude"
"""``q_wb`` (x, y, z, w) in the state, ``δθ`` [rad] (``thx thy thz``) in the covariance."""
ACCEL_BIAS = "accel_bias"
"""``b_a`` [m/s²], entries ``bax bay baz``."""
GYRO_BIAS = "gyro_bias"
"""``b_g`` [rad/s], entries ``bgx bgy bgz``."""
LEVER_ARM = "lever_arm"
"""``p_bs`` [m], entries ``lx ly lz``."""

_STATE_ENTRIES: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {
        POSITION: ("px", "py", "pz"),
        VELOCITY: ("vx", "vy", "vz"),
        ATTITUDE: ("qx", "qy", "qz", "qw"),
        ACCEL_BIAS: ("bax", "bay", "baz"),
        GYRO_BIAS: ("bgx", "bgy", "bgz"),
        LEVER_ARM: ("lx", "ly", "lz"),
    }
)
_COV_ENTRIES: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {**_STATE_ENTRIES, ATTITUDE: ("thx", "thy", "thz")}
)
BLOCK_NAMES: tuple[str, ...] = tuple(_STATE_ENTRIES)
"""Every block name a built-in filter can export."""


@dataclass(frozen=True, slots=True)
class Layout:
    """Entry names of a vector and its named blocks.

    Attributes:
        names: One name per entry (``px … baz``), shape (n,).
        blocks: Block name → slice of the vector, in order.
    """

    names: tuple[str, ...]
    blocks: Mapping[str, slice]


def _layout(entries: Mapping[str, tuple[str, ...]], blocks: tuple[str, ...]) -> Layout:
    names: list[str] = []
    slices: dict[str, slice] = {}
    for block in blocks:
        if block not in entries:
            msg = f"Unknown state block {block!r}; choose from {list(entries)}"
            raise ValueError(msg)
        slices[block] = slice(len(names), len(names) + len(entries[block]))
        names.extend(entries[block])
    return Layout(tuple(names), MappingProxyType(slices))


def state_layout(*blocks: str) -> Layout:
    """Layout of ``Estimate.x`` made of ``blocks`` in order (attitude as a quaternion, 4 entries)."""
    return _layout(_STATE_ENTRIES, blocks)


def cov_layout(*blocks: str) -> Layout:
    """Layout of the rows of ``Estimate.P`` made of ``blocks`` (attitude as ``δθ``, 3 rows)."""
    return _layout(_COV_ENTRIES, blocks)


def layout_from_names(names: tuple[str, ...], *, covariance: bool = False) -> Layout:
    """Blocks of a user's vector: each run of names that spells a whole block exactly.

    Args:
        names: Entry names, e.g. ``("px", "py", "pz", "vx", "vy", "vz")``.
        covariance: Match the covariance spellings (``thx thy thz`` for attitude).

    Returns:
        The layout; names that form no block stay unnamed.
    """
    entries = _COV_ENTRIES if covariance else _STATE_ENTRIES
    slices: dict[str, slice] = {}
    for block, spelled in entries.items():
        for start in range(len(names) - len(spelled) + 1):
            if names[start : start + len(spelled)] == spelled:
                slices[block] = slice(start, start + len(spelled))
                break
    return Layout(tuple(names), MappingProxyType(slices))
