"""``estwork info LOG``: what a log holds."""

from __future__ import annotations

import argparse
import math

from estwork.io.inventory import Inventory, StreamInfo

__all__ = ["add_arguments", "format_inventory", "run"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``info``."""
    p.add_argument("log", help="bag (.bag, ROS 2 folder, .mcap), EuRoC folder, TUM, CSV or Parquet")


def _num(value: float, fmt: str) -> str:
    return "-" if math.isnan(value) else format(value, fmt)


def _row(s: StreamInfo) -> list[str]:
    decoded = s.first_t_ns >= 0
    return [
        s.name,
        s.msgtype.replace("/msg/", "/"),
        s.role + ("+q" if s.has_orientation and s.role == "imu" else ""),
        str(s.count),
        _num(s.rate_hz, ".2f"),
        str(s.first_t_ns) if decoded else "-",
        str(s.last_t_ns) if decoded else "-",
        _num(s.span_s, ".3f"),
        _num(s.delay_median_s * 1e3, ".3f"),
        _num(s.delay_max_s * 1e3, ".3f"),
        s.frame_id + (f" -> {s.child_frame_id}" if s.child_frame_id else ""),
    ]


def format_inventory(inv: Inventory) -> str:
    """The ``info`` table as text."""
    head = [
        "stream",
        "type",
        "role",
        "count",
        "rate_hz",
        "first_t_ns",
        "last_t_ns",
        "span_s",
        "delay_med_ms",
        "delay_max_ms",
        "frame",
    ]
    rows = [head, *(_row(s) for s in inv.streams)]
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    lines = [f"{inv.path}  ({inv.format})"]
    for r in rows:
        lines.append("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=False)).rstrip())
    truth = [s.name for s in inv.streams if s.role == "truth"]
    lines.append(f"truth: {'yes (' + ', '.join(truth) + ')' if truth else 'no'}")
    frames = sorted(
        {s.frame_id for s in inv.streams if s.frame_id}
        | {s.child_frame_id for s in inv.streams if s.child_frame_id}
    )
    lines.append(f"frame ids: {', '.join(frames) if frames else '-'}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Print the inventory of ``args.log``."""
    from estwork.cli import progress_enabled
    from estwork.io.inventory import inventory

    inv = inventory(args.log, progress=progress_enabled(args))
    print(format_inventory(inv))
    return 0
