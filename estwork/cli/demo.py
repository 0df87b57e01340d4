"""``estwork demo [-o DIR] [--quick]``: shipped logs through several filters and strategies, then the report.

The demo is a compare (:func:`estwork.compare.run_compare`) over the shipped logs × ekf, eskf ×
naive, reprocess, with the tuning of the simulator that made the logs and the initial state from
the truth.  ``DIR`` is the compare's folder (``jobs/<job_id>/``, ``results.parquet``,
``results.csv``, ``report/``) plus ``summary.json``: the three numbers the demo prints.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import statistics
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from estwork.cli.options import MAX_JOBS, bounded_int

if TYPE_CHECKING:
    from estwork.compare import CompareSpec

__all__ = [
    "DATASETS",
    "FILTERS",
    "STRATEGIES",
    "SUMMARY_KEYS",
    "TUNING",
    "add_arguments",
    "demo_spec",
    "run",
    "run_demo",
    "summarise",
]

DATASETS = Path(__file__).resolve().parents[2] / "datasets"
"""The shipped logs (``datasets/manifest.toml``)."""

FULL_LOGS = ("figure8", "t3_3_gust")
"""The demo's logs: the figure-eight, where the pose delay matters, and the Challenge 3 hover in gusts
(the hover and wind logs, which tell the same as the gust one, are left out to keep it about a minute)."""
QUICK_LOGS = ("figure8",)
TUNING = Path(__file__).resolve().parents[1] / "filters" / "tunings" / "euroc_c3_sim.toml"
"""The tuning of every demo job: the noise of the simulator that made the shipped logs."""
FILTERS = ("ekf", "eskf")
STRATEGIES = ("naive", "reprocess")
SUMMARY_KEYS = ("best_position_rmse_m", "reprocess_gain", "nees_in_band_fraction")
"""Keys of ``summary.json`` that a fresh run must reproduce (wall times are not among them)."""
SUMMARY = "summary.json"
DEFAULT_OUT = Path("reports/demo")
"""Where ``estwork demo`` writes by default (the repository keeps a copy there)."""
_COMMITTED_COPY = {"summary.json", "results.csv", "report"}
"""What git keeps of a demo folder (``reports/.gitignore``): replaceable with ``--force``."""


def demo_spec(*, quick: bool, datasets: Path = DATASETS, command: str = "estwork demo") -> CompareSpec:
    """The demo's compare: :data:`FULL_LOGS` (figure8 alone if ``quick``) × ekf, eskf × naive, reprocess.

    Args:
        quick: Run the figure-eight alone (4 jobs instead of 8).
        datasets: Folder of the shipped logs.
        command: The command line, recorded in every run.

    Returns:
        The spec, with the :data:`TUNING` file and ``init = "truth"``.
    """
    from estwork.compare import CompareSpec, LogSource, ReplayOptions

    logs = QUICK_LOGS if quick else FULL_LOGS
    return CompareSpec(
        logs=tuple(LogSource(datasets / f"{name}.bag") for name in logs),
        filters=FILTERS,
        strategies=STRATEGIES,
        configs=(TUNING,),
        options=ReplayOptions(init="truth"),
        command=command,
    )


def summarise(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The three numbers of the demo from its results rows (``log``, ``filter``, ``oosm`` + metrics).

    Args:
        rows: One mapping per job; ``log`` is the log's path or name (its stem is shown).

    Returns:
        ``best_position_rmse_m`` [m] and ``best_run`` (lowest online position RMSE),
        ``reprocess_gain`` (median over log × filter of naive / reprocess online position
        RMSE), ``reprocess_gain_by_log`` (the same median per log stem),
        ``nees_in_band_fraction`` (of the best run; 0.95 for a consistent filter),
        ``runs`` (the number of rows).

    Raises:
        ValueError: No row has a finite ``position_rmse_m``.
    """
    scored = [
        r for r in rows if isinstance(r.get("position_rmse_m"), float) and math.isfinite(r["position_rmse_m"])
    ]
    if not scored:
        msg = "no demo run has a position RMSE; see the error column of results.csv"
        raise ValueError(msg)
    best = min(scored, key=lambda r: r["position_rmse_m"])
    gains: list[float] = []
    by_log: dict[str, list[float]] = {}
    for r in scored:
        if r["oosm"] != "naive":
            continue
        twin = [
            q
            for q in scored
            if q["oosm"] == "reprocess" and (q["log"], q["filter"]) == (r["log"], r["filter"])
        ]
        if twin:
            gains.append(r["position_rmse_m"] / twin[0]["position_rmse_m"])
            by_log.setdefault(Path(str(r["log"])).stem, []).append(gains[-1])
    nees = best.get("nees_in_band_fraction")
    return {
        "best_position_rmse_m": best["position_rmse_m"],
        "best_run": f"{best['filter']}/{best['oosm']} on {Path(str(best['log'])).stem}",
        "reprocess_gain": statistics.median(gains) if gains else math.nan,
        "reprocess_gain_by_log": {k: statistics.median(v) for k, v in sorted(by_log.items())},
        "nees_in_band_fraction": nees if isinstance(nees, float) and math.isfinite(nees) else None,
        "runs": len(rows),
    }


def _check_replaceable(out: Path, spec: CompareSpec, *, force: bool) -> None:
    """Refuse ``out`` unless a fresh demo may replace it once the new one is finished.

    An earlier demo folder may be replaced with ``force`` (a compare with the demo's
    ``summary.json``; any other compare is the user's and is refused), and so may the copy git keeps of one
    (``summary.json``, ``results.csv``, ``report/`` and nothing else, no marker); that copy at the
    default ``reports/demo`` is replaced without ``force``, so the README's first command runs in a
    fresh clone.

    Raises:
        OutputError: ``out`` is unusable, exists without ``force``, or is not a demo folder.
    """
    from estwork.outputs import check_output, read_marker

    committed_default = Path(out).absolute() == DEFAULT_OUT.absolute()  # the repo's copy of the demo
    if (force or committed_default) and out.is_dir() and not out.is_symlink() and read_marker(out) is None:
        names = {p.name for p in out.iterdir()}
        if names and names <= _COMMITTED_COPY and (out / SUMMARY).is_file():
            return
    check_output(out, inputs=spec.inputs(), force=force, kind="compare")
    if out.is_dir() and not (out / SUMMARY).is_file():  # a compare the user ran, not a demo
        from estwork.errors import OutputError

        msg = (
            f"output {str(out)!r} holds a compare that `estwork demo` did not write (no {SUMMARY}); "
            "--force replaces only a demo: choose another path"
        )
        raise OutputError(msg)


def run_demo(
    out: Path, *, quick: bool, workers: int = 2, force: bool = False, command: str = "estwork demo"
) -> dict[str, Any]:
    """Run the demo into ``out`` and return its summary (with ``report``, the index.html path).

    Args:
        out: The demo folder.
        quick: The figure-eight alone (4 jobs).
        workers: Jobs run at once (local processes).
        force: Replace an existing demo folder.
        command: The command line, recorded in every run.

    Returns:
        The summary (:func:`summarise`) plus ``report``, ``failed`` (job ids) and ``wall_s``.

    Raises:
        OutputError: ``out`` is unusable or exists without ``force``.
    """
    import tempfile
    import time

    from estwork.compare import run_compare
    from estwork.outputs import replace_dir, write_atomic_text

    out = Path(os.path.abspath(out))
    spec = demo_spec(quick=quick, command=command)
    _check_replaceable(out, spec, force=force)
    out.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    # the new demo is built beside the old one and swapped in when finished: an interrupted
    # demo leaves the earlier folder as it was
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    tmp.rmdir()  # a unique name; compare makes the folder itself
    try:
        result = run_compare(spec, tmp, jobs=workers, progress=sys.stderr.isatty())
        rows = [{str(k): v for k, v in row.items()} for row in result.results.to_dict("records")]
        summary = summarise(rows)
        write_atomic_text(tmp / SUMMARY, json.dumps(summary, indent=1, sort_keys=True) + "\n")
        replace_dir(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    report = out / "report" / "index.html"
    return summary | {
        "report": str(report),
        "failed": list(result.failed),
        "wall_s": time.perf_counter() - t0,
    }


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``demo``."""
    p.add_argument(
        "-o", "--out", type=Path, default=DEFAULT_OUT, help="output folder (default reports/demo)"
    )
    p.add_argument(
        "--quick", action="store_true", help="figure8 alone instead of two logs (4 runs, the CI size)"
    )
    p.add_argument(
        "--jobs",
        type=bounded_int("jobs", 1, MAX_JOBS),
        default=2,
        metavar="N",
        help="replays in parallel (default 2)",
    )
    p.add_argument("--force", action="store_true", help="replace an existing demo folder")


def _change(gain: float) -> str:
    """``7.6x lower`` for a naive / reprocess RMSE ratio of 7.6, ``1.08x higher`` for 0.93."""
    return f"{gain:.1f}x lower" if gain >= 1 else f"{1 / gain:.2f}x higher"


def run(args: argparse.Namespace) -> int:
    """Run the demo and print where the report is and the three numbers that matter."""
    from estwork.cli import command_line

    s = run_demo(args.out, quick=args.quick, workers=args.jobs, force=args.force, command=command_line(args))
    print(f"report: {s['report']}", file=sys.stdout)
    print(
        f"best online position RMSE: {100 * s['best_position_rmse_m']:.2f} cm ({s['best_run']}, "
        f"best of {s['runs']} runs)",
        file=sys.stdout,
    )
    per_log = s["reprocess_gain_by_log"]
    changes = [f"{_change(g)} on {log}" for log, g in per_log.items()]
    print(
        f"reprocess vs naive: online position RMSE {'; '.join(changes) or 'n/a'} when late poses are "
        "fused at their capture time (naive / reprocess, median over filters)",
        file=sys.stdout,
    )
    nees = s["nees_in_band_fraction"]
    shown = "n/a" if nees is None else f"{100 * nees:.0f} %"
    print(
        f"NEES (position, velocity) inside its 95 % band: {shown} of steps for the best run "
        "(about 95 % when the filter's covariance is honest)",
        file=sys.stdout,
    )
    if s["failed"]:
        print(f"failed jobs: {', '.join(s['failed'])} (see results.csv)", file=sys.stdout)
    return 0
