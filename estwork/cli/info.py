"""``estwork info LOG``: what a log holds."""

from __future__ import annotations

import argparse
import math
import warnings
from collections.abc import Callable
from typing import TYPE_CHECKING, TypeVar

from estwork.cli.options import MAX_TIME_OFFSET_S, AppendOnce, StoreOnce, finite_float
from estwork.errors import DataWarning

if TYPE_CHECKING:
    from estwork.io.inventory import Inventory, StreamInfo
    from estwork.io.log import Log

__all__ = [
    "add_arguments",
    "add_log_options",
    "format_inventory",
    "given_offset_s",
    "load_selected",
    "pose_time_offset",
    "run",
    "summary_key",
]

T = TypeVar("T")


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``info``."""
    p.add_argument("log", help="bag (.bag, ROS 2 folder, .mcap), EuRoC folder, TUM, CSV or Parquet")
    add_log_options(p)


def add_log_options(p: argparse.ArgumentParser, *, several_poses: bool = False) -> None:
    """The options that choose streams of a log (shared by the commands that load one).

    With ``several_poses`` (``replay``), ``--pose-topic`` and ``--pose-time-offset`` may be
    given once per pose sensor (lists in ``args``, None when not given).
    """
    p.add_argument("--imu-topic", help="IMU topic (found by type when omitted)")
    p.add_argument(
        "--pose-topic",
        action=AppendOnce if several_poses else StoreOnce,
        help="pose topic, or EuRoC stream leica0 / vicon0"
        + ("; repeat it for several pose sensors (the first is the main one)" if several_poses else ""),
    )
    p.add_argument("--truth", help="truth topic of the same log, or a TUM / EuRoC ground-truth file")
    p.add_argument(
        "--pose-time-offset",
        type=pose_time_offset if several_poses else pose_time_offset_seconds,
        action="append" if several_poses else "store",
        default=None if several_poses else 0.0,
        metavar="S",
        help="added to every pose stamp [s], for sensors whose clock is off"
        + (
            " ('auto': estimated); once per --pose-topic, in the same order"
            if several_poses
            else " (estwork calibrate estimates it)"
        ),
    )
    p.add_argument("--no-cache", action="store_true", help="decode again instead of using the cache")


def pose_time_offset(text: str) -> float | str:
    """``replay --pose-time-offset``: seconds, or ``auto`` (estimated by the innovation likelihood)."""
    if text.strip().lower() == "auto":
        return "auto"
    return finite_float("seconds", -MAX_TIME_OFFSET_S, MAX_TIME_OFFSET_S)(text)


def pose_time_offset_seconds(text: str) -> float:
    """``--pose-time-offset`` of the commands other than ``replay``: seconds only."""
    if text.strip().lower() == "auto":
        msg = (
            "'auto' is for estwork replay; here give seconds (estwork calibrate estimates them: "
            "its pose_time_offset_s)"
        )
        raise argparse.ArgumentTypeError(msg)
    return finite_float("seconds", -MAX_TIME_OFFSET_S, MAX_TIME_OFFSET_S)(text)


def given_offset_s(args: argparse.Namespace) -> float:
    """The (first sensor's) ``--pose-time-offset`` at load [s] (0 for ``auto``, estimated afterwards)."""
    value = getattr(args, "pose_time_offset", 0.0)
    if isinstance(value, list):  # repeatable (replay): the first sensor's
        value = value[0] if value else 0.0
    return 0.0 if value is None or isinstance(value, str) else float(value)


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
    """Print the inventory of ``args.log``, the streams a replay would use and the sensor description.

    What follows the inventory is kept in the cache beside it (:func:`summary_key`), so
    that ``info`` on an unchanged log imports neither pandas nor the decoders.
    """
    from estwork.cli import progress_enabled
    from estwork.io.inventory import inventory

    inv = inventory(args.log, progress=progress_enabled(args), cache=not args.no_cache)
    print(format_inventory(inv))
    key = summary_key(args) if inv.cacheable and not args.no_cache else ""
    parts = _cached_summary(key) if key else None
    if parts is not None:
        for notes, text in parts:
            for note in notes:
                warnings.warn(note, DataWarning, stacklevel=2)
            if text:
                print(text)
        return 0
    notes, (text, log) = _with_warnings(lambda: _selection(args))
    parts = [(notes, text)]
    print(text)
    if log is not None:
        notes, text = _with_warnings(lambda: _description(log))
        parts.append((notes, text))
        if text:
            print(text)
    if key:
        from estwork.io.cache import cache_put_json

        cache_put_json(key, {"parts": [{"warnings": n, "text": t} for n, t in parts]})
    return 0


SUMMARY_VERSION = 2
"""Part of the cache key of ``info``'s summary: bump when what it prints changes."""


def summary_key(args: argparse.Namespace) -> str:
    """The cache key of what ``info`` prints after the inventory ("" when it is not cached).

    Keyed like the inventory (:func:`estwork.io.cache.cache_key`: path, sizes, mtimes,
    content fingerprint) and by the stream options; a ``--truth`` file by its own key.
    A ``--truth`` folder is not keyed (its fingerprint could read a whole EuRoC folder).
    """
    from pathlib import Path

    from estwork import __version__
    from estwork.io.cache import cache_key

    truth_file: str | None = None
    if args.truth is not None:
        candidate = Path(args.truth)
        if candidate.is_dir():
            return ""
        if candidate.is_file():
            truth_file = cache_key(candidate, {"truth": True})
    options = {
        "info": SUMMARY_VERSION,
        "estwork": __version__,
        "imu_topic": args.imu_topic,
        "pose_topic": args.pose_topic,
        "truth": args.truth,
        "truth_file": truth_file,
        "pose_time_offset_s": given_offset_s(args),
    }
    return cache_key(Path(args.log), options)


def _cached_summary(key: str) -> list[tuple[list[str], str]] | None:
    """The cached (warnings, text) parts of ``info``'s summary, or None on a miss or a bad entry."""
    from estwork.io.cache import cache_get_json

    doc = cache_get_json(key)
    if doc is None:
        return None
    try:
        parts = [([str(n) for n in part["warnings"]], str(part["text"])) for part in doc["parts"]]
    except (KeyError, TypeError):
        return None
    return parts or None


def _selection(args: argparse.Namespace) -> tuple[str, Log | None]:
    """The ``selected:`` line and the loaded Log (None when the choice of streams is ambiguous)."""
    from estwork.errors import AmbiguousStreamError

    try:
        log = load_selected(args)
    except AmbiguousStreamError as err:
        return f"selected: nothing yet: {err}", None
    return format_selection(log), log


def _description(log: Log) -> str:
    """The sensor description of a loaded log ("" when it describes nothing)."""
    from estwork.io.sensors import describe_log, format_description

    return format_description(describe_log(log))


def _with_warnings(step: Callable[[], T]) -> tuple[list[str], T]:
    """Run ``step``; its data warnings are issued as they would be and returned, one line each."""
    pending: list[warnings.WarningMessage] = []
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", DataWarning)
            try:
                value = step()
            finally:
                pending = list(caught)
    finally:  # issued again outside, so that callers see them even when the step failed
        for w in pending:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return [str(w.message) for w in pending if issubclass(w.category, DataWarning)], value


def load_selected(args: argparse.Namespace) -> Log:
    """``estwork.io.load`` with the stream options of :func:`add_log_options`."""
    from estwork.cli import progress_enabled
    from estwork.io import load

    if isinstance(args.pose_topic, list) or isinstance(args.pose_time_offset, list):
        from estwork.cli.sensors import load_sensors_of_args

        return load_sensors_of_args(args)
    return load(
        args.log,
        imu_topic=args.imu_topic,
        pose_topic=args.pose_topic,
        truth=args.truth,
        pose_time_offset_s=given_offset_s(args),
        cache=not args.no_cache,
        progress=progress_enabled(args),
    )


def format_selection(log: object) -> str:
    """One line per stream of a loaded Log: what a replay would use."""
    from estwork.io import Log

    assert isinstance(log, Log)
    m = log.meta
    parts = [
        f"selected: imu {m.imu_topic or '-'} ({len(log.imu)} samples"
        f"{', with orientation' if log.has_orientation else ''}),",
        f"pose {m.pose_topic or '-'} ({len(log.pose)}"
        f"{' poses' if log.pose_has_orientation else ' positions'}"
        f"{f', stamps shifted {m.pose_time_offset_s:+g} s' if m.pose_time_offset_s else ''}),",
        f"truth {m.truth_topic or '-'} ({0 if log.truth is None else len(log.truth)})",
    ]
    text = " ".join(parts)
    if m.p_bs is not None:
        text += f"; sensor lever arm p_bs = [{', '.join(f'{v:g}' for v in m.p_bs)}] m"
    return text
