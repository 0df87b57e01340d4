"""``estwork demo [-o DIR] [--quick]``: shipped logs through several filters and strategies, then the report.

The demo is a small compare: a list of jobs (log × filter × strategy, default tunings,
initial state from the truth), each identified by a hash of its inputs and written as a
run folder ``DIR/jobs/<job_id>/``; ``DIR/results.csv`` (one row per job),
``DIR/summary.json`` (the three numbers it prints) and ``DIR/report/`` (the report of every
run).  ``DIR`` is written atomically with a ``compare`` marker.

The jobs run here through :func:`estwork.replay.replay` and
:func:`estwork.replay.rundir.write_run` (:func:`run_demo_jobs`); once ``estwork.compare``
is in the tree, that function is the one to replace by ``run_compare(spec, DIR, jobs=N)``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import statistics
import sys
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = [
    "DATASETS",
    "DemoJob",
    "add_arguments",
    "demo_jobs",
    "run",
    "run_demo",
    "run_demo_jobs",
    "summarise",
]

DATASETS = Path(__file__).resolve().parents[2] / "datasets"
"""The shipped logs (``datasets/manifest.toml``)."""

FULL_LOGS = ("t3_1_hover", "t3_2_wind", "t3_3_gust", "figure8")
QUICK_LOGS = ("figure8",)
TUNING = Path(__file__).resolve().parents[1] / "filters" / "tunings" / "euroc_c3_sim.toml"
"""The tuning of every demo job: the noise of the simulator that made the shipped logs."""
FILTERS = ("ekf", "eskf")
STRATEGIES = ("naive", "reprocess")
OOSM_OPTIONS = {"horizon_s": 2.0, "tolerance_s": 0.02}
SUMMARY_KEYS = ("best_position_rmse_m", "reprocess_gain", "nees_in_band_fraction")
"""Keys of ``summary.json`` that a fresh run must reproduce (wall times are not among them)."""


@dataclass(frozen=True, slots=True)
class DemoJob:
    """One replay of the demo.

    Attributes:
        log: The log file.
        filter_name: Registered filter.
        strategy: Registered delay strategy.
    """

    log: Path
    filter_name: str
    strategy: str

    @property
    def job_id(self) -> str:
        """First 16 hex of a sha256 over the log's bytes, filter, strategy, tuning and options."""
        from estwork.config import to_mapping

        digest = hashlib.sha256(self.log.read_bytes()).hexdigest()
        spec = {
            "log_sha256": digest,
            "filter": self.filter_name,
            "oosm": self.strategy,
            "tuning": to_mapping(demo_tuning()),
            "options": OOSM_OPTIONS,
            "init": "truth",
        }
        return hashlib.sha256(json.dumps(spec, sort_keys=True, default=str).encode()).hexdigest()[:16]


def demo_tuning() -> Any:
    """The :class:`estwork.filters.Tuning` of the demo (:data:`TUNING`)."""
    from estwork.filters import load_tuning

    return load_tuning(TUNING)


def demo_jobs(*, quick: bool, datasets: Path = DATASETS) -> list[DemoJob]:
    """The job list: every shipped log (figure8 alone with ``quick``) × ekf, eskf × naive, reprocess."""
    logs = QUICK_LOGS if quick else FULL_LOGS
    return [DemoJob(datasets / f"{n}.bag", f, s) for n in logs for f in FILTERS for s in STRATEGIES]


def _shown(path: Path) -> str:
    """``path`` relative to the current folder when it lies below it (reports show no home folders)."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def _run_job(job: DemoJob, out: Path, command: str) -> Path:
    """Replay one job into the run folder ``out`` (what ``estwork replay`` does, defaults throughout)."""
    from dataclasses import asdict, replace

    from estwork.config import to_mapping
    from estwork.eval import metrics, with_nees
    from estwork.eval.metrics import truth_at_estimates
    from estwork.filters import make_filter
    from estwork.io import load
    from estwork.oosm import pick_options
    from estwork.replay import DEFAULT_BACKEND, replay
    from estwork.replay.rundir import write_run

    log = load(job.log)
    tuning = demo_tuning()
    if log.meta.p_bs is not None:
        tuning = tuning.with_lever_arm(log.meta.p_bs)
    if log.meta.q_bs is not None:
        tuning = replace(tuning, sensor_rotation_xyzw=tuple(log.meta.q_bs))
    options = pick_options(job.strategy, OOSM_OPTIONS)
    est = replay(
        log,
        make_filter(job.filter_name, tuning),
        job.strategy,
        tuning,
        init="truth",
        strategy_options=options,
    )
    est = with_nees(est, log.truth)
    config = {
        "command": command,
        "log": _shown(job.log),
        "job_id": job.job_id,
        "filter": job.filter_name,
        "oosm": job.strategy,
        "oosm_options": asdict(options),
        "init": "truth",
        "imu_topic": log.meta.imu_topic,
        "pose_topic": log.meta.pose_topic,
        "truth": log.meta.truth_topic,
        "backend": DEFAULT_BACKEND,
        "tuning": to_mapping(tuning),
    }
    at = truth_at_estimates(log.truth, est.states.index) if log.truth is not None else None
    return write_run(out, est, config, metrics(est, log.truth), truth_at=at)


def run_demo_jobs(jobs: Sequence[DemoJob], out: Path, *, workers: int, command: str) -> list[Path]:
    """Run every job into ``out/jobs/<job_id>/`` (in ``workers`` processes); the run folders in job order."""
    folders = [out / "jobs" / j.job_id for j in jobs]
    if workers <= 1:
        return [_run_job(j, f, command) for j, f in zip(jobs, folders, strict=True)]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(_run_job, jobs, folders, [command] * len(jobs)))


def summarise(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The three numbers of the demo from its results rows (``log``, ``filter``, ``oosm`` + metrics).

    Returns:
        ``best_position_rmse_m`` and ``best_run`` (lowest online position RMSE),
        ``reprocess_gain`` (median over log × filter of naive / reprocess online position
        RMSE), ``nees_in_band_fraction`` (of the best run; 0.95 for a consistent filter).
    """
    scored = [r for r in rows if isinstance(r.get("position_rmse_m"), float)]
    best = min(scored, key=lambda r: r["position_rmse_m"])
    gains = []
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
    return {
        "best_position_rmse_m": best["position_rmse_m"],
        "best_run": f"{best['filter']}/{best['oosm']} on {best['log']}",
        "reprocess_gain": statistics.median(gains) if gains else math.nan,
        "nees_in_band_fraction": best.get("nees_in_band_fraction"),
        "runs": len(rows),
    }


def run_demo(
    out: Path, *, quick: bool, workers: int = 2, force: bool = False, command: str = "estwork demo"
) -> dict[str, Any]:
    """Run the demo into ``out`` and return its summary (with ``report``, the index.html path).

    Raises:
        OutputError: ``out`` is unusable or exists without ``force``.
    """
    import pandas as pd

    from estwork.outputs import atomic_dir, check_output
    from estwork.replay.rundir import read_run
    from estwork.report.build import write_report

    jobs = demo_jobs(quick=quick)
    check_output(out, inputs=[j.log for j in jobs], force=force, kind="compare")
    with atomic_dir(out, "compare", marker={"demo": True, "quick": quick}) as tmp:
        folders = run_demo_jobs(jobs, tmp, workers=workers, command=command)
        rows = []
        for job, folder in zip(jobs, folders, strict=True):
            m = read_run(folder).metrics
            scalars = {k: v for k, v in m.items() if not isinstance(v, list)}
            rows.append({"job_id": job.job_id, "status": "done", "log": job.log.stem, **scalars})
        pd.DataFrame(rows).to_csv(tmp / "results.csv", index=False)
        summary = summarise(rows)
        (tmp / "summary.json").write_text(
            json.dumps(summary, indent=1, sort_keys=True) + "\n", encoding="utf-8"
        )
        what = " × ".join(
            [", ".join(sorted({j.log.stem for j in jobs})), ", ".join(FILTERS), ", ".join(STRATEGIES)]
        )
        write_report(folders, tmp / "report", title=f"estwork demo: {what}")
    return summary | {"report": str(Path(out) / "report" / "index.html")}


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``demo``."""
    p.add_argument(
        "-o", "--out", type=Path, default=Path("reports/demo"), help="output folder (default reports/demo)"
    )
    p.add_argument(
        "--quick", action="store_true", help="figure8 alone instead of four logs (4 runs, the CI size)"
    )
    p.add_argument("--jobs", type=int, default=2, metavar="N", help="replays in parallel (default 2)")
    p.add_argument("--force", action="store_true", help="replace an existing demo folder")


def run(args: argparse.Namespace) -> int:
    """Run the demo and print where the report is and the three numbers that matter."""
    from estwork.cli import command_line

    s = run_demo(args.out, quick=args.quick, workers=args.jobs, force=args.force, command=command_line(args))
    print(f"report: {s['report']}", file=sys.stdout)
    print(f"best online position RMSE: {s['best_position_rmse_m']:.4f} m ({s['best_run']})", file=sys.stdout)
    print(
        f"reprocess vs naive: online position RMSE {s['reprocess_gain']:.2f}x lower "
        "(naive / reprocess, median over log × filter)",
        file=sys.stdout,
    )
    nees = s["nees_in_band_fraction"]
    shown = "n/a" if nees is None else f"{nees:.2f}"
    print(
        f"NEES (p, v) inside its 95 % band: {shown} of steps for the best run (0.95 if consistent)",
        file=sys.stdout,
    )
    return 0
