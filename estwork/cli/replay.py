"""``estwork replay LOG --filter F --oosm S -o RUN``: one replay and its metrics."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from estwork.cli.info import add_log_options, load_selected

__all__ = ["add_arguments", "run"]


def _vector(text: str) -> tuple[float, float, float]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        msg = f"expected X,Y,Z in metres, got {text!r}"
        raise argparse.ArgumentTypeError(msg) from None
    if len(values) != 3:
        msg = f"expected three values X,Y,Z, got {text!r}"
        raise argparse.ArgumentTypeError(msg)
    return values[0], values[1], values[2]


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``replay``."""
    p.add_argument("log", help="log to replay (any format estwork info reads)")
    p.add_argument(
        "--filter", required=True, help="filter name (ekf, ukf, ekf-nobias, ekf-lever, eskf, ukf-eskf)"
    )
    p.add_argument("--oosm", default="reprocess", help="delay strategy: naive, drop, reprocess or horizon")
    p.add_argument("--config", type=Path, help="tuning TOML (see estwork.filters.tuning)")
    p.add_argument("-o", "--out", type=Path, required=True, help="run folder to write")
    p.add_argument("--lever-arm", type=_vector, metavar="X,Y,Z", help="sensor origin in the body p_bs [m]")
    p.add_argument(
        "--init", choices=("truth", "data"), help="initial state from the first truth sample or the data"
    )
    p.add_argument("--gate", action="store_true", help="enable the chi-square innovation gate")
    p.add_argument("--horizon", type=float, default=2.0, metavar="S", help="reprocess history [s]")
    p.add_argument(
        "--drop-tolerance", type=float, default=0.02, metavar="S", help="drop: oldest accepted lag [s]"
    )
    add_log_options(p)
    from estwork.cli.calibrate import add_search_options

    add_search_options(p)


def run(args: argparse.Namespace) -> int:
    """Load, replay, score and write the run folder."""
    from dataclasses import asdict, replace

    from estwork.cli import progress_enabled
    from estwork.cli.calibrate import calibrated_offset, resolve_tuning
    from estwork.cli.info import given_offset_s
    from estwork.config import to_mapping
    from estwork.eval import metrics, with_nees
    from estwork.eval.time_offset import shift_pose_stamps
    from estwork.filters import make_filter, names
    from estwork.io.progress import progress_bar
    from estwork.oosm import pick_options
    from estwork.replay import DEFAULT_BACKEND, DivergenceError, replay
    from estwork.replay.rundir import write_run

    if args.filter not in names():
        make_filter(args.filter)  # raises with the valid names
    log = load_selected(args)
    tuning = resolve_tuning(args, log)
    offset_s, offset_std_s = given_offset_s(args), None
    if args.pose_time_offset == "auto":  # estimated on a slice, then the whole log replayed with it
        found = calibrated_offset(args, log, tuning)
        log = shift_pose_stamps(log, found.offset_s)
        offset_s, offset_std_s = found.offset_s, found.std_s
        if not args.quiet:
            print(f"pose time offset: {offset_s:+.5f} ± {offset_std_s:.5f} s (auto)", file=sys.stderr)
    if args.gate:
        tuning = replace(tuning, gate=replace(tuning.gate, enabled=True))
    # each strategy takes the flags its options declare; unknown names fail before the work
    options = pick_options(args.oosm, {"horizon_s": args.horizon, "tolerance_s": args.drop_tolerance})
    filt = make_filter(args.filter, tuning)
    config = {
        "log": str(args.log),
        "filter": args.filter,
        "oosm": args.oosm,
        "oosm_options": asdict(options),
        "init": args.init or ("config" if tuning.initial.x0 else "data"),
        "imu_topic": log.meta.imu_topic,
        "pose_topic": log.meta.pose_topic,
        "truth": log.meta.truth_topic,
        "pose_time_offset_s": offset_s,
        **({} if offset_std_s is None else {"pose_time_offset_std_s": offset_std_s}),
        "backend": DEFAULT_BACKEND,
        "tuning": to_mapping(tuning),
    }
    total = len(log.imu) + len(log.pose)
    tick, close = progress_bar(total, progress_enabled(args), f"replay {args.filter}/{args.oosm}")
    try:
        est = replay(log, filt, args.oosm, tuning, init=args.init, strategy_options=options, tick=tick)
    except DivergenceError as err:
        close()
        kept = with_nees(err.estimates, log.truth)
        partial = metrics(kept, log.truth)
        partial["diverged"] = str(err)
        write_run(args.out, kept, config, partial)
        raise
    finally:
        close()
    est = with_nees(est, log.truth)
    result = metrics(est, log.truth)
    write_run(args.out, est, config, result)
    keys = (
        "position_rmse_m",
        "velocity_rmse_mps",
        "nees_in_band_fraction",
        "nis_in_band_fraction",
        "updates_applied",
        "updates_too_late",
        "imu_steps_per_s",
    )
    summary = ", ".join(
        f"{k} {result[k]:.4g}" if isinstance(result.get(k), float) else f"{k} {result.get(k)}"
        for k in keys
        if k in result
    )
    print(f"{args.out}: {args.filter}/{args.oosm}: {summary}", file=sys.stdout)
    return 0
