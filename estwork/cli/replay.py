"""``estwork replay LOG --filter F --oosm S -o RUN``: one replay and its metrics."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from estwork.cli.info import add_log_options, load_selected
from estwork.cli.names import add_filter_option, add_strategy_option
from estwork.cli.options import (
    BACKEND_CHOICES,
    MAX_HORIZON_S,
    MIN_HORIZON_S,
    non_negative_seconds,
    positive_seconds,
    vector3,
)

if TYPE_CHECKING:
    from collections.abc import Mapping

    from estwork.filters.base import Filter
    from estwork.filters.tuning import Tuning
    from estwork.io.log import Log
    from estwork.replay.sources import ResolvedTuning

__all__ = ["add_arguments", "resolve_args_tuning", "run"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``replay``."""
    p.add_argument("log", help="log to replay (any format estwork info reads)")
    add_filter_option(p)
    add_strategy_option(p)
    p.add_argument("--config", type=Path, help="tuning TOML (see estwork.filters.tuning)")
    p.add_argument("-o", "--out", type=Path, required=True, help="run folder to write")
    p.add_argument("--force", action="store_true", help="replace an existing run folder (only a run folder)")
    p.add_argument(
        "--lever-arm",
        type=vector3("metres"),
        action="append",
        metavar="X,Y,Z",
        help="sensor origin in the body p_bs [m]; once per --pose-topic, in the same order",
    )
    p.add_argument(
        "--init", choices=("truth", "data"), help="initial state from the first truth sample or the data"
    )
    p.add_argument("--gate", action="store_true", help="enable the chi-square innovation gate")
    p.add_argument(
        "--horizon",
        type=positive_seconds(MIN_HORIZON_S, MAX_HORIZON_S),
        default=2.0,
        metavar="S",
        help="reprocess history [s]",
    )
    p.add_argument(
        "--drop-tolerance",
        type=non_negative_seconds(MAX_HORIZON_S),
        default=0.02,
        metavar="S",
        help="drop: oldest accepted lag [s]",
    )
    p.add_argument(
        "--odometry-bag",
        type=Path,
        metavar="PATH",
        help="also write the online estimate as nav_msgs/Odometry (.bag ROS 1, .mcap, bare name ROS 2)",
    )
    p.add_argument(
        "--backend",
        choices=BACKEND_CHOICES,
        default="filterpy",
        help="whole-loop backend: filterpy (the reference, default), fast (compiled ekf/eskf/ukf/"
        "ukf-eskf × naive/drop/reprocess), auto (fast where a kernel runs the replay exactly, else filterpy)",
    )
    add_log_options(p, several_poses=True)
    from estwork.cli.calibrate import add_search_options

    add_search_options(p)


def resolve_args_tuning(args: argparse.Namespace, log: Log) -> ResolvedTuning:
    """The tuning of a run: ``--lever-arm``/``--gate`` > ``--config`` > the log's description > defaults.

    With several pose sensors the i-th ``--lever-arm`` is the i-th ``--pose-topic``'s (the
    first sets ``lever_arm_m``, later ones their ``[[sensors]]`` tables).

    Args:
        args: Parsed options (``filter``, ``config``, ``lever_arm``, ``gate``).
        log: The loaded log (its sensor description and extrinsics).

    Returns:
        The tuning and where each of its values came from.

    Raises:
        ConfigError: ``--lever-arm`` given for some sensors only.
    """
    from estwork.cli.sensors import apply_sensor_options, lever_arms
    from estwork.io.sensors import describe_log
    from estwork.replay.sources import data_layer, resolve_tuning

    overrides: dict[str, tuple[object, str]] = {}
    arms = lever_arms(args)
    if arms:
        overrides["lever_arm_m"] = ([float(v) for v in arms[0]], "cli:--lever-arm")
    if getattr(args, "gate", False):
        overrides["gate.enabled"] = (True, "cli:--gate")
    resolved = resolve_tuning(
        args.filter, config=args.config, data=data_layer(describe_log(log), log), overrides=overrides
    )
    return apply_sensor_options(args, log, resolved)


def _check_initial_table(filt: Filter, tuning: Tuning, provenance: Mapping[str, str]) -> None:
    """Refuse ``[initial] x0`` / ``p0_var`` of the wrong length for ``filt``, naming where it came from.

    Raises:
        ConfigError: The first such key, its source (``config:FILE``) and the filter's layout.
    """
    from estwork.errors import ConfigError
    from estwork.replay.init import initial_size_mismatch

    mismatch = initial_size_mismatch(filt, tuning)
    if mismatch is not None:
        key, given, names = mismatch
        source = provenance.get(f"initial.{key}", "the tuning")
        msg = (
            f"[initial] {key} ({source}) has {given} values, filter {filt.name!r} needs "
            f"{len(names)} ({', '.join(names)}); fix the file or choose a filter of that layout"
        )
        raise ConfigError(msg)


def _check_odometry_bag(args: argparse.Namespace) -> None:
    """``--odometry-bag``: a bag name, outside the log and the run folder, replaced only with ``--force``.

    Raises:
        OutputError: The path is unusable (before any work starts).
    """
    import os

    from estwork.errors import OutputError
    from estwork.io.bag_owner import written_by_estwork
    from estwork.outputs import check_output
    from estwork.replay.odometry import odometry_storage

    bag, run_dir = Path(os.path.abspath(args.odometry_bag)), Path(os.path.abspath(args.out))
    if bag == run_dir or run_dir in bag.parents or bag in run_dir.parents:
        msg = (
            f"--odometry-bag {str(args.odometry_bag)!r} overlaps the run folder {str(args.out)!r}; "
            "write the bag beside the run folder"
        )
        raise OutputError(msg)
    check_output(
        args.odometry_bag,
        inputs=[Path(args.log)],
        force=args.force,
        kind="odometry bag",
        recognise=written_by_estwork,
    )
    odometry_storage(args.odometry_bag)  # a name that names no bag is refused before the work


def run(args: argparse.Namespace) -> int:
    """Load, replay, score and write the run folder."""
    from dataclasses import asdict

    from estwork.cli import command_line, progress_enabled
    from estwork.cli.calibrate import calibrated_offset, undetermined
    from estwork.cli.info import given_offset_s
    from estwork.cli.sensors import pose_offsets
    from estwork.config import to_mapping
    from estwork.errors import DataError
    from estwork.eval import metrics, with_nees
    from estwork.eval.metrics import truth_at_estimates
    from estwork.eval.time_offset import shift_pose_stamps
    from estwork.filters import make_filter, names
    from estwork.io.progress import progress_bar
    from estwork.oosm import STRATEGIES, pick_options
    from estwork.outputs import check_output
    from estwork.replay import DivergenceError, replay
    from estwork.replay.rundir import RUN_KIND, write_run
    from estwork.replay.sensors import check_sensor_tables
    from estwork.replay.sources import nest

    inputs = [Path(args.log)] + [Path(p) for p in (args.config, args.truth) if p and Path(p).exists()]
    check_output(args.out, inputs=inputs, force=args.force, kind=RUN_KIND)
    if args.filter not in names():
        make_filter(args.filter)  # raises with the valid names
    log = load_selected(args)
    resolved = resolve_args_tuning(args, log)
    tuning = resolved.tuning
    check_sensor_tables(log, tuning)  # a [[sensors]] topic this replay does not load: a typo, most likely
    offset_s, offset_std_s = given_offset_s(args), None
    offsets = pose_offsets(args)  # one per sensor; "auto" only for one
    if offsets == ["auto"]:  # estimated on a slice, then the whole log replayed with it
        found = calibrated_offset(args, log, tuning)
        why = undetermined(found, args, log)
        if why:
            msg = f"--pose-time-offset auto: {why}; give the offset with --pose-time-offset S"
            raise DataError(msg)
        log = shift_pose_stamps(log, found.offset_s)
        offset_s, offset_std_s = found.offset_s, found.std_s
        if not args.quiet:
            print(f"pose time offset: {offset_s:+.5f} ± {offset_std_s:.5f} s (auto)", file=sys.stderr)
    # each strategy takes the flags its options declare; unknown names fail before the work
    options = pick_options(args.oosm, {"horizon_s": args.horizon, "tolerance_s": args.drop_tolerance})
    filt = make_filter(args.filter, tuning)
    _check_initial_table(filt, tuning, resolved.provenance)
    if args.odometry_bag is not None:
        _check_odometry_bag(args)
    config = {
        "command": command_line(args),
        "log": str(args.log),
        "filter": args.filter,
        "oosm": args.oosm,
        "oosm_options": asdict(options),
        "init": args.init or ("config" if tuning.initial.x0 else "data"),
        "imu_topic": log.meta.imu_topic,
        "pose_topic": log.meta.pose_topic,
        **(
            {
                "pose_topics": [p.topic for p in log.pose_streams],
                "pose_time_offsets_s": [float(v) for v in offsets],
            }
            if log.extra_poses
            else {}
        ),
        "truth": log.meta.truth_topic,
        "pose_time_offset_s": offset_s,
        **({} if offset_std_s is None else {"pose_time_offset_std_s": offset_std_s}),
        "backend": args.backend,
        "tuning": to_mapping(tuning),
        "provenance": nest(resolved.provenance),
    }
    total = len(log.imu) + sum(len(f) for f in log.poses.values())
    compiled = False
    if args.backend in ("fast", "auto"):
        from estwork.fast.api import has_kernel

        compiled = has_kernel(args.filter, args.oosm)
    parts = "" if compiled else STRATEGIES[args.oosm].cls.compiled_parts
    if compiled or parts:
        from estwork.cli.kernel_notice import first_use_notice

        first_use_notice(args.filter, args.oosm, enabled=progress_enabled(args), parts=parts)
    tick, close = progress_bar(total, progress_enabled(args), f"replay {args.filter}/{args.oosm}")
    try:
        est = replay(
            log,
            filt,
            args.oosm,
            tuning,
            init=args.init,
            strategy_options=options,
            tick=tick,
            backend=args.backend,
        )
    except DivergenceError as err:
        close()
        kept = with_nees(err.estimates, log.truth)
        partial = metrics(kept, log.truth)
        partial["diverged"] = str(err)
        at = truth_at_estimates(log.truth, kept.states.index) if log.truth is not None else None
        write_run(
            args.out, kept, config, partial, truth_at=at, marker={"diverged": str(err)}, attitude_wb=log.imu
        )
        raise
    finally:
        close()
    if compiled or parts:
        from estwork.cli.kernel_notice import mark_used

        mark_used(args.filter, args.oosm, parts)
    est = with_nees(est, log.truth)
    result = metrics(est, log.truth)
    at = truth_at_estimates(log.truth, est.states.index) if log.truth is not None and len(log.truth) else None
    write_run(args.out, est, config, result, truth_at=at, attitude_wb=log.imu)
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
    if args.odometry_bag is not None:
        from estwork.replay.odometry import write_odometry_bag

        write_odometry_bag(args.odometry_bag, est, log)
    print(f"{args.out}: {args.filter}/{args.oosm}: {summary}", file=sys.stdout)
    return 0
