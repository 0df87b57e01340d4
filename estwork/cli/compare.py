"""``estwork compare LOG... --filters F,... --oosm S,... -o DIR``: every combination, a table, a report.

``estwork compare RUN... -o DIR`` over flight folders of ``estwork fly`` tabulates their contest
scores instead (:mod:`estwork.compare.flights`): nothing is flown again.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from estwork.cli.info import add_log_options
from estwork.cli.names import filter_list, strategy_list
from estwork.cli.options import BACKEND_CHOICES, MAX_JOBS, AppendOnce, StoreOnce, bounded_int, vector3

if TYPE_CHECKING:
    import pandas as pd

    from estwork.compare import Grid

__all__ = ["add_arguments", "run"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``compare``."""
    p.add_argument(
        "logs",
        nargs="+",
        metavar="LOG",
        help="logs to replay (any format estwork info reads), or flight folders of estwork fly to tabulate",
    )
    p.add_argument(
        "--filters",
        type=filter_list,
        metavar="F,...",
        help="filter names, e.g. ekf,ukf,eskf (needed for logs)",
    )
    p.add_argument(
        "--oosm",
        type=strategy_list,
        default=("reprocess",),
        metavar="S,...",
        help="delay strategies, e.g. naive,reprocess",
    )
    p.add_argument(
        "--config",
        type=Path,
        action=AppendOnce,
        default=[],
        metavar="T.toml",
        help="tuning TOML; repeat to compare tunings (default: each filter's own)",
    )
    p.add_argument("--grid", type=Path, metavar="GRID.toml", help="tuning values or scale factors to sweep")
    p.add_argument("-o", "--out", type=Path, required=True, help="compare folder (resumed when it exists)")
    p.add_argument(
        "--jobs", "-j", type=bounded_int("jobs", 1, MAX_JOBS), default=1, metavar="N", help="jobs run at once"
    )
    p.add_argument("--executor", choices=("local", "dask"), default="local", help="where jobs run")
    p.add_argument(
        "--scheduler", metavar="ADDR", help="Dask scheduler, tcp://HOST:8786 (default: a LocalCluster)"
    )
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
    p.add_argument("--gate", action="store_true", help="enable the chi-square innovation gate")
    p.add_argument("--horizon", type=float, default=2.0, metavar="S", help="reprocess history [s]")
    p.add_argument(
        "--drop-tolerance", type=float, default=0.02, metavar="S", help="drop: oldest accepted lag [s]"
    )
    p.add_argument(
        "--backend",
        choices=BACKEND_CHOICES,
        default="filterpy",
        help="replay backend of every job (fast/auto also run jobs that differ only in noise as one batch)",
    )
    add_log_options(p)


def _command(args: argparse.Namespace) -> str:
    """The command line, as typed when it was the console script's, else its main parts."""
    if sys.argv[1:2] == ["compare"]:
        return shlex.join(["estwork", *sys.argv[1:]])
    parts = ["estwork", "compare", *args.logs, "--filters", ",".join(args.filters or ())]
    parts += ["--oosm", ",".join(args.oosm), "-o", str(args.out)]
    return shlex.join(parts)


def _run_flights(args: argparse.Namespace) -> int:
    """Tabulate flight folders (a compare folder over flights is rewritten when run again)."""
    from estwork.compare.flights import FLIGHT_COMPARE_KIND, compare_flights
    from estwork.outputs import read_marker

    marker = read_marker(args.out) if args.out.is_dir() else None
    again = marker is not None and marker.get("kind") == FLIGHT_COMPARE_KIND
    result = compare_flights([Path(p) for p in args.logs], args.out, command=_command(args), force=again)
    print(f"{args.out}: {len(result.results)} flights; table {args.out / 'results.md'}")
    print(result.markdown, end="")
    return 0


def _grid_point(best: pd.Series, grid: Grid | None) -> str:
    """``, key = value, ...`` of the job's grid point (its results columns), "" without a grid."""
    if grid is None:
        return ""
    parts = []
    for column in (axis.column for axis in grid.axes):
        value = best.get(column)
        shown = f"{value:.4g}" if isinstance(value, float) else str(value)
        parts.append(f"{column} = {shown}")
    return "".join(f", {p}" for p in parts)


def run(args: argparse.Namespace) -> int:
    """Plan, run (or resume) and tabulate the compare; or tabulate flight folders."""
    from estwork.cli import progress_enabled
    from estwork.compare import CompareSpec, LogSource, ReplayOptions, load_grid, run_compare
    from estwork.compare.flights import is_flight_folder
    from estwork.errors import ConfigError

    flights = [is_flight_folder(Path(p)) for p in args.logs]
    if any(flights):
        if not all(flights):
            others = [p for p, f in zip(args.logs, flights, strict=True) if not f]
            msg = (
                f"compare takes logs to replay or flight folders to tabulate, not both; not flight folders: "
                f"{', '.join(others)}"
            )
            raise ConfigError(msg)
        return _run_flights(args)
    if args.filters is None:
        msg = "compare needs --filters F,... (e.g. --filters ekf,eskf) to replay logs"
        raise ConfigError(msg)

    sources = tuple(
        LogSource(
            Path(log),
            imu_topic=args.imu_topic,
            pose_topic=args.pose_topic,
            truth=args.truth,
            pose_time_offset_s=args.pose_time_offset,
            cache=not args.no_cache,
        )
        for log in args.logs
    )
    spec = CompareSpec(
        logs=sources,
        filters=args.filters,
        strategies=args.oosm,
        configs=tuple(args.config),
        grid=load_grid(args.grid) if args.grid is not None else None,
        options=ReplayOptions(
            init=args.init,
            gate=args.gate,
            horizon_s=args.horizon,
            drop_tolerance_s=args.drop_tolerance,
            lever_arm_m=args.lever_arm,
            backend=args.backend,
        ),
        command=_command(args),
    )
    result = run_compare(
        spec,
        args.out,
        jobs=args.jobs,
        executor=args.executor,
        progress=progress_enabled(args),
        scheduler=args.scheduler,
    )
    n = len(result.job_ids)
    done = n - len(result.failed)
    print(
        f"{args.out}: {n} job{'' if n == 1 else 's'}, {len(result.ran)} run now, "
        f"{len(result.skipped)} done before, "
        f"{len(result.failed)} failed, {len(result.diverged)} diverged; results {args.out / 'results.csv'}"
        + (f"; report {result.report}" if result.report is not None else "")
    )
    table = result.results
    if done and "position_rmse_m" in table.columns:
        best = table.sort_values("position_rmse_m", na_position="last").iloc[0]
        print(
            f"lowest position_rmse_m {best['position_rmse_m']:.4g} m: {best['filter']}/{best['oosm']} "
            f"({best['config']}{_grid_point(best, spec.grid)}, job {best['job_id']})"
        )
    if result.failed:
        first = table.loc[table["status"] == "failed", "error"].iloc[0]
        print(
            f"estwork: error: {len(result.failed)} of {n} jobs failed (first: {first}); see "
            f"{args.out / 'jobs'}/<job_id>/error.json and run the same command again to retry them",
            file=sys.stderr,
        )
        return 1
    return 0
