"""``estwork sample OUT``: write a small synthetic flight log to try estwork on."""

from __future__ import annotations

import argparse
from pathlib import Path

from estwork.cli.options import (
    MAX_SAMPLE_DURATION_S,
    MIN_SAMPLE_DURATION_S,
    LazyChoices,
    positive_seconds,
    seed,
)

__all__ = ["add_arguments", "is_estwork_log", "output_format", "run", "save_formats"]


def save_formats() -> tuple[str, ...]:
    """The formats ``--format`` takes: those the format registry can write."""
    from estwork.io.save import SAVE_FORMATS

    return SAVE_FORMATS


def is_estwork_log(path: Path) -> bool:
    """Whether ``path`` holds a log estwork wrote (what ``--force`` may replace without a marker).

    A bag of a format estwork writes is not enough: it must carry estwork's mark
    (:mod:`estwork.io.bag_owner`), so that a recording is never replaced.
    """
    from estwork.errors import DataError
    from estwork.io.bag_owner import written_by_estwork
    from estwork.io.formats import detect_format

    try:
        return detect_format(path) in save_formats() and written_by_estwork(path)
    except DataError:
        return False


_BY_SUFFIX = {".bag": "ros1", ".mcap": "mcap", "": "ros2"}
"""The format an output name implies without ``--format``: a bare name is a ROS 2 bag folder."""


def output_format(out: Path, given: str | None) -> str:
    """The format to write ``out`` in: ``given``, else the one its suffix names.

    Raises:
        OutputError: No ``--format`` and a suffix that names no format estwork writes
            (``run.txt`` would otherwise become a bag folder of that name).
    """
    if given is not None:
        return given
    if out.suffix.lower() in _BY_SUFFIX:
        return _BY_SUFFIX[out.suffix.lower()]
    from estwork.errors import OutputError

    msg = (
        f"{str(out)!r}: estwork writes a .bag (ROS 1), a .mcap, or a folder; name the output "
        f"flight.bag, flight.mcap or flight/, or give --format ({', '.join(save_formats())})"
    )
    raise OutputError(msg)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``sample``."""
    p.add_argument("out", type=Path, help="output path (flight.bag, a folder, or flight.mcap)")
    p.add_argument(
        "--format",
        choices=LazyChoices(save_formats),
        default=None,
        metavar="FORMAT",
        help="output format: %(choices)s (default: ros1 for .bag, mcap for .mcap, ros2 for a bare name)",
    )
    p.add_argument(
        "--duration",
        type=positive_seconds(MIN_SAMPLE_DURATION_S, MAX_SAMPLE_DURATION_S),
        default=20.0,
        metavar="S",
        help=f"flight length [s], {MIN_SAMPLE_DURATION_S:g} to {MAX_SAMPLE_DURATION_S:g}",
    )
    p.add_argument("--seed", type=seed, default=0, help="noise seed")
    p.add_argument("--force", action="store_true", help="replace an existing output")


def run(args: argparse.Namespace) -> int:
    """Write the synthetic flight of :mod:`estwork.sim.kinematic`."""
    from estwork.io import save
    from estwork.outputs import check_output
    from estwork.sim.kinematic import SyntheticSpec, synthetic_log

    check_output(args.out, force=args.force, kind="log", recognise=is_estwork_log)
    fmt = output_format(args.out, args.format)
    log = synthetic_log(SyntheticSpec(duration_s=args.duration), seed=args.seed)
    path = save(log, args.out, format=fmt, overwrite=args.force)
    print(
        f"wrote {path} ({fmt}): {len(log.imu)} IMU samples at 200 Hz, {len(log.pose)} poses at "
        "20 Hz arriving 0.1 s late, truth"
    )
    return 0
