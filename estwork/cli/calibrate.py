"""``estwork calibrate LOG -o DIR``: the pose sensor's clock offset by the innovation likelihood."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

from estwork.cli.info import add_log_options, given_offset_s, load_selected
from estwork.cli.names import add_filter_option
from estwork.cli.options import (
    MAX_CALIB_WINDOW_S,
    MAX_HORIZON_S,
    MAX_TIME_OFFSET_S,
    MIN_CALIB_WINDOW_S,
    MIN_OFFSET_STEP_S,
    StoreOnce,
    finite_float,
    positive_seconds,
    vector3,
)

if TYPE_CHECKING:
    from estwork.eval.time_offset import OffsetResult, OffsetSearch
    from estwork.filters.tuning import Tuning
    from estwork.io.log import Log

__all__ = [
    "add_arguments",
    "add_search_options",
    "calibrated_offset",
    "resolve_tuning",
    "run",
    "undetermined",
]


def add_search_options(p: argparse.ArgumentParser) -> None:
    """The options of the offset search (shared with ``replay --pose-time-offset auto``)."""
    offset = finite_float("seconds", -MAX_TIME_OFFSET_S, MAX_TIME_OFFSET_S)
    p.add_argument("--offset-min", type=offset, default=-0.3, metavar="S", help="smallest candidate [s]")
    p.add_argument("--offset-max", type=offset, default=0.3, metavar="S", help="largest candidate [s]")
    p.add_argument(
        "--offset-step",
        type=positive_seconds(MIN_OFFSET_STEP_S, MAX_HORIZON_S),
        default=0.05,
        metavar="S",
        help="coarse grid step [s]",
    )
    p.add_argument(
        "--calib-window",
        type=positive_seconds(MIN_CALIB_WINDOW_S, MAX_CALIB_WINDOW_S),
        default=20.0,
        metavar="S",
        help="log slice scored by the search [s]",
    )


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``calibrate``."""
    p.add_argument("log", help="log to calibrate (any format estwork info reads)")
    p.add_argument("-o", "--out", type=Path, required=True, help="calibration folder to write")
    add_filter_option(p, default="eskf", help_text="filter replayed for the likelihood (default eskf)")
    p.add_argument("--config", type=Path, help="tuning TOML (see estwork.filters.tuning)")
    p.add_argument(
        "--lever-arm",
        type=vector3("metres"),
        action=StoreOnce,
        metavar="X,Y,Z",
        help="sensor origin in the body p_bs [m]",
    )
    p.add_argument(
        "--init", choices=("truth", "data"), help="initial state from the first truth sample or the data"
    )
    p.add_argument("--force", action="store_true", help="replace an existing calibration folder")
    add_search_options(p)
    add_log_options(p)


def resolve_tuning(args: argparse.Namespace, log: Log) -> Tuning:
    """The tuning a replay of ``log`` uses: ``--lever-arm`` > ``--config`` > the log > defaults."""
    from estwork.cli.replay import resolve_args_tuning

    return resolve_args_tuning(args, log).tuning


def search_from_args(args: argparse.Namespace) -> OffsetSearch:
    """The :class:`~estwork.eval.time_offset.OffsetSearch` of the command line."""
    from estwork.errors import ConfigError
    from estwork.eval.time_offset import OffsetSearch

    if not args.offset_max > args.offset_min:
        msg = (
            f"--offset-min {args.offset_min:g} s is not below --offset-max {args.offset_max:g} s: "
            "the search range is empty"
        )
        raise ConfigError(msg)
    return OffsetSearch(
        min_s=args.offset_min,
        max_s=args.offset_max,
        step_s=args.offset_step,
        window_s=args.calib_window,
        filter=args.filter,
        init=args.init,
    )


def calibrated_offset(args: argparse.Namespace, log: Log, tuning: Tuning) -> OffsetResult:
    """Run the search on ``log`` (loaded without offset), printing each evaluation on a terminal.

    The lines are the search's progress: like the progress bars, they go to a terminal's
    stderr only, never when piped or under ``--quiet`` (``calibration.json`` holds the curve).
    """
    from estwork.cli import progress_enabled
    from estwork.eval.time_offset import estimate_pose_time_offset

    shown = progress_enabled(args)

    def show(tau: float, loglik: float) -> None:
        if shown:
            print(f"calibrate: offset {tau:+.4f} s: log L {loglik:.2f}", file=sys.stderr, flush=True)

    return estimate_pose_time_offset(log, tuning, search_from_args(args), progress=show)


def undetermined(result: OffsetResult, args: argparse.Namespace, log: Log) -> str:
    """Why ``result`` does not fix the offset (its 95 % interval reaches the search range), or ""."""
    from estwork.eval.time_offset import MIN_SCORED

    if result.identified:
        return ""
    if result.measurements < MIN_SCORED:
        return (
            f"{log.meta.source}: only {result.measurements} pose measurement(s) of {log.meta.pose_topic} "
            f"were scored (at least {MIN_SCORED} fix a clock offset): give a longer --calib-window or log"
        )
    low, high = result.interval_s
    given = given_offset_s(args)  # the search ran around it: its range is relative to it
    lo_s, hi_s = args.offset_min + given, args.offset_max + given
    ends = [f"{v:+g} s" for v, free in ((lo_s, low is None), (hi_s, high is None)) if free]
    finite = [v for v in result.logliks if math.isfinite(v)]
    spread = "no finite log L"
    varies = max(finite) - min(finite) if finite else 0.0
    if finite:
        spread = f"log L varies by {varies:.2f} nats over the range"
    head = (
        f"{log.meta.source}: the likelihood does not determine the clock offset of {log.meta.pose_topic} "
        f"within [{lo_s:+g}, {hi_s:+g}] s: its 95 % interval reaches {' and '.join(ends)} ({spread}); "
    )
    edge = min((lo_s, hi_s), key=lambda end: abs(result.offset_s - end))
    if varies > SHAPED_NATS and abs(result.offset_s - edge) <= args.offset_step:
        start = ""
        if args.init != "truth":
            start = ", or the filter's start-up transient is scored: try --init truth"
        return head + (
            f"log L is highest at the end of the range ({edge:+g} s): the offset may lie beyond it (widen "
            f"--offset-min/--offset-max){start}"
        )
    return head + (
        "the log moves too little in the scored window, or the offset lies outside the range "
        "(widen --offset-min/--offset-max)"
    )


SHAPED_NATS = 10.0
"""A curve that varies by more than this over the range has a shape: flat it is not."""


def _plot(result: OffsetResult, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 4.0), dpi=110)
    ax.plot(result.offsets_s, result.logliks, "o-", ms=3, lw=1)
    ax.axvline(result.offset_s, color="C3", lw=1, label=f"{result.offset_s * 1e3:+.2f} ms")
    ax.set_xlabel("pose time offset [s]")
    ax.set_ylabel("innovation log-likelihood [nats]")
    ax.set_title(f"clock offset: {result.offset_s * 1e3:+.2f} ± {result.std_s * 1e3:.2f} ms")
    ax.legend(loc="best")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    """Load, search the offset, write ``calibration.json`` and ``loglik_curve.png``."""
    from estwork.errors import DataWarning
    from estwork.outputs import atomic_dir, check_output

    log_path = Path(args.log)
    inputs = [log_path] + ([Path(args.truth)] if args.truth and Path(args.truth).exists() else [])
    check_output(args.out, inputs=inputs, force=args.force, kind="calibration")
    log = load_selected(args)
    tuning = resolve_tuning(args, log)
    result = calibrated_offset(args, log, tuning)
    # the stamps were already shifted by the given --pose-time-offset: every offset written is the
    # total, the value to pass
    given = given_offset_s(args)
    result = dataclasses.replace(
        result,
        offset_s=result.offset_s + given,
        offsets_s=tuple(v + given for v in result.offsets_s),
        interval_s=(
            None if result.interval_s[0] is None else result.interval_s[0] + given,
            None if result.interval_s[1] is None else result.interval_s[1] + given,
        ),
    )
    body = result.as_dict()
    body |= {"log": str(args.log), "pose_topic": log.meta.pose_topic, "filter": args.filter}
    marker = {"command": " ".join(["estwork", *sys.argv[1:]]), "log": str(args.log)}
    with atomic_dir(args.out, "calibration", marker=marker) as tmp:
        (tmp / "calibration.json").write_text(json.dumps(body, indent=2) + "\n", encoding="utf-8")
        _plot(result, tmp / "loglik_curve.png")
    low, high = result.interval_s
    why = undetermined(result, args, log)
    if why:
        warnings.warn(f'{why}; calibration.json says "identified": false', DataWarning, stacklevel=1)
    interval = "open" if low is None or high is None else f"{low:+.5f} to {high:+.5f}"
    std = body["pose_time_offset_std_s"]
    print(
        f"{args.out}: pose_time_offset_s {body['pose_time_offset_s']:+.5f} "
        f"± {'n/a' if std is None else f'{std:.5f}'} s (95 % interval {interval}; "
        f"{result.measurements} measurements scored)"
    )
    return 0
