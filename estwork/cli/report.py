"""``estwork report RUN... [-o DIR]``: the estimation report of one or several run folders."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["add_arguments", "default_output", "run"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``report``."""
    p.add_argument("runs", nargs="+", type=Path, metavar="RUN", help="run folders (estwork replay -o RUN)")
    p.add_argument("-o", "--out", type=Path, help="report folder (default reports/<name>/)")
    p.add_argument("--title", help="heading of the report (default: what the runs compare)")
    p.add_argument("--force", action="store_true", help="replace an existing report folder")


def default_output(runs: list[Path]) -> Path:
    """``reports/<name>``: the run folder's name for one run, else ``compare-<first>-and-<n>-more``."""
    first = runs[0].resolve().name or "run"
    name = first if len(runs) == 1 else f"compare-{first}-and-{len(runs) - 1}-more"
    return Path("reports") / name


def run(args: argparse.Namespace) -> int:
    """Write the report and say where it is."""
    from estwork.report.build import write_report

    runs = list(args.runs)
    seen: dict[Path, Path] = {}
    for run_dir in runs:
        key = run_dir.resolve()
        if key in seen:
            from estwork.errors import ConfigError

            msg = f"run folder {str(run_dir)!r} is given twice (as {str(seen[key])!r}); give each run once"
            raise ConfigError(msg)
        seen[key] = run_dir
    out = args.out if args.out is not None else default_output(runs)
    title = args.title or (
        f"Estimation report: {runs[0].name}"
        if len(runs) == 1
        else f"Estimation report: {len(runs)} runs compared"
    )
    index = write_report(runs, out, title=title, force=args.force)
    print(f"report: {index}", file=sys.stdout)
    return 0
