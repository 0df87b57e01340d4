"""``estwork demo [-o DIR] [--quick]``: the workbench end to end on the shipped logs, in one report.

What it runs, from the shipped simulated logs (``datasets/``) and scenarios:

- a compare (:func:`estwork.compare.run_compare`) over the logs × ekf, eskf × every delay
  strategy (naive, reprocess, horizon, larsen, retrodict), with the tuning of the simulator
  that made the logs and the initial state from the truth;
- ``estwork tune`` of the eskf with reprocess on the figure-eight, started from the filter's
  defaults (the log carries no noise description) and fitted on the innovations alone;
- ``estwork fly`` of the wind task 3.2 in closed loop on the ekf's estimate, with and
  without delay compensation, scored against the seed team's figures.

The tune and the flights run after the compare (so that its timings are its own), two at a
time, as child processes (:mod:`estwork.cli.side_tasks`).  ``DIR`` is the compare's
folder (``jobs/<job_id>/``, ``results.parquet``, ``results.csv``) plus ``tune/``,
``flights/<name>/``, ``report/`` (the comparison, then a section on the tuning and one on
the flights, then every run) and ``summary.json`` (what the demo prints,
:mod:`estwork.cli.demo_summary`).  It is built in ``DIR.partial`` beside ``DIR`` and swapped in
when finished; an interrupted demo's finished jobs, tune and flights stay there, and the same
command goes on from them.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import sys
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from estwork.cli.demo_summary import STRICT_KEYS, summarise, summarise_flights, summarise_tune
from estwork.cli.options import MAX_JOBS, bounded_int

if TYPE_CHECKING:
    from estwork.compare import CompareResult, CompareSpec

__all__ = [
    "DATASETS",
    "FILTERS",
    "FLIGHTS",
    "STRATEGIES",
    "SUMMARY_KEYS",
    "TUNE",
    "TUNING",
    "SideTask",
    "add_arguments",
    "demo_spec",
    "run",
    "run_demo",
    "side_tasks",
    "summarise",
]

DATASETS = Path(__file__).resolve().parents[2] / "datasets"
"""The shipped logs (``datasets/manifest.toml``)."""

FULL_LOGS = ("figure8", "t3_3_gust")
"""The demo's logs: the figure-eight, where the pose delay matters, and the Challenge 3 hover in gusts
(the hover and wind logs, which tell the same as the gust one, are left out to keep it about a minute)."""
QUICK_LOGS = ("figure8",)
TUNING = Path(__file__).resolve().parents[1] / "filters" / "tunings" / "euroc_c3_sim.toml"
"""The tuning of every compare job: the noise of the simulator that made the shipped logs."""
FILTERS = ("ekf", "eskf")
STRATEGIES = ("naive", "reprocess", "horizon", "larsen", "retrodict")
TUNE = ("figure8", "eskf", "reprocess")
"""What ``tune`` fits: log, filter, delay strategy (the compare's job of these, with :data:`TUNING`, is its
reference)."""
FLIGHTS = (("t3_2_wind", "ekf", "reprocess"), ("t3_2_wind", "ekf", "naive"))
"""The closed-loop flights: scenario, filter, delay strategy (default gains and flight tuning)."""
SUMMARY_KEYS = STRICT_KEYS
"""Keys of ``summary.json`` that a fresh run must reproduce (wall times are not among them)."""
SUMMARY = "summary.json"
DEFAULT_OUT = Path("reports/demo")
"""Where ``estwork demo`` writes by default (the repository keeps a copy there)."""
_COMMITTED_COPY = {"summary.json", "results.csv", "report"}
"""What git keeps of a demo folder (``reports/.gitignore``): replaceable with ``--force``."""


def demo_spec(*, quick: bool, datasets: Path = DATASETS, command: str = "estwork demo") -> CompareSpec:
    """The demo's compare: :data:`FULL_LOGS` (figure8 alone if ``quick``) × filters × strategies.

    Args:
        quick: Run the figure-eight alone (10 jobs instead of 20).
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


@dataclass(frozen=True, slots=True)
class SideTask:
    """An estwork command the demo runs beside its compare, writing into the demo folder.

    Attributes:
        name: Its folder in the demo folder (``tune``, ``flights/t3_2_wind_ekf_reprocess``).
        argv: The command's arguments, ``-o`` relative to the demo folder (where it runs).
    """

    name: str
    argv: tuple[str, ...]

    def shown(self, out: Path) -> str:
        """The command as a reader would type it from the current folder (``-o`` into ``out``)."""
        import shlex

        args = list(self.argv)
        args[args.index("-o") + 1] = _relative(out / self.name)
        return shlex.join(["estwork", *(_relative(Path(a)) if a.startswith("/") else a for a in args)])


def _relative(path: Path) -> str:
    """``path`` relative to the current folder when it lies below it, else as given."""
    try:
        return str(Path(os.path.abspath(path)).relative_to(Path.cwd()))
    except ValueError:
        return str(path)


def side_tasks(datasets: Path = DATASETS) -> list[SideTask]:
    """The tune (:data:`TUNE`) and the flights (:data:`FLIGHTS`), each quiet."""
    log, filt, oosm = TUNE
    tasks = [
        SideTask(
            "tune",
            (
                "tune",
                str((datasets / f"{log}.bag").absolute()),
                "--filter",
                filt,
                "--oosm",
                oosm,
                "--init",
                "truth",
                "-o",
                "tune",
                "--quiet",
            ),
        )
    ]
    for scenario, filt, oosm in FLIGHTS:
        name = f"flights/{scenario}_{filt}_{oosm}"
        tasks.append(
            SideTask(name, ("fly", scenario, "--filter", filt, "--oosm", oosm, "-o", name, "--quiet"))
        )
    return tasks


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """Ctrl-C and SIGTERM are ignored until the block is done: a clean-up that a repeated interrupt
    (the children see the signal too) cut short would leave half a folder."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held = (signal.SIGINT, signal.SIGTERM)
    before = [signal.signal(s, signal.SIG_IGN) for s in held]
    try:
        yield
    finally:
        for s, handler in zip(held, before, strict=True):
            signal.signal(s, handler)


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
    out: Path,
    *,
    quick: bool,
    workers: int = 2,
    force: bool = False,
    command: str = "estwork demo",
    progress: bool = False,
) -> dict[str, Any]:
    """Run the demo into ``out`` and return its summary (with ``report``, the index.html path).

    Args:
        out: The demo folder.
        quick: The figure-eight alone (10 compare jobs instead of 20; the tune and the flights
            are the same).
        workers: Compare jobs run at once (local processes); the tune and the flights follow,
            two at a time.
        force: Replace an existing demo folder.
        command: The command line, recorded in every run.
        progress: Progress bars on stderr (over the compare's jobs, then the rest).

    Returns:
        The summary (:func:`estwork.cli.demo_summary.summarise` plus ``tune`` and
        ``flights``) plus ``report``, ``failed`` (job ids and side tasks, each with its
        reason) and ``wall_s``.

    Raises:
        OutputError: ``out`` is unusable or exists without ``force``.
    """
    import time

    from estwork.cli.side_tasks import SideRunner
    from estwork.compare import run_compare
    from estwork.io.progress import progress_bar
    from estwork.outputs import commit, replace_dir, write_atomic_text

    out = Path(os.path.abspath(out))
    spec = demo_spec(quick=quick, command=command)
    _check_replaceable(out, spec, force=force)
    out.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    # the new demo is built in DIR.partial beside the old one and swapped in when finished: an
    # interrupted demo leaves the earlier folder as it was, and its finished work for the next run
    tmp = _partial(out, spec)
    tasks = side_tasks()
    runner: SideRunner | None = None
    try:
        # the compare first, alone: its jobs' wall times and steps/s are then not shared with the rest
        result = run_compare(spec, tmp, jobs=workers, progress=progress, report=False)
        (tmp / "flights").mkdir(exist_ok=True)
        todo = [t for t in tasks if not _finished(tmp / t.name)]  # the others ran before an interruption
        runner = SideRunner([(t.name, t.argv) for t in todo], tmp, lanes=2)
        tick, close = progress_bar(len(tasks), progress, "demo: tune, flights")
        try:
            tick(len(tasks) - len(todo))
            codes = runner.wait(tick)
        finally:
            close()
        failed_side: dict[str, str] = {}
        for task in tasks:
            code, line = codes.get(task.name, (0, ""))
            shutil.rmtree(tmp / f"{task.name}.partial", ignore_errors=True)  # a failed tune's evaluations
            if not (code == 0 and _finished(tmp / task.name)):
                failed_side[task.name] = line or f"exit code {code}"
        reference = _reference_run(result, tmp)
        summary = _summary(result, tmp, tasks, failed_side, reference)
        _write_report(tmp, out, tasks, summary, result.runs, reference, quick=quick)
        write_atomic_text(tmp / SUMMARY, json.dumps(summary, indent=1, sort_keys=True) + "\n")
        commit(tmp, out, replace_dir)  # unless something else took the path meanwhile
    except KeyboardInterrupt:  # Ctrl-C or SIGTERM (estwork.cli.stops.Terminated)
        print(
            f"estwork: demo: its finished work is kept in {tmp}; the same command goes on from it",
            file=sys.stderr,
        )
        raise
    finally:
        with _signals_held():
            if runner is not None:
                runner.stop()
    for line in runner.warnings:
        print(line, file=sys.stderr)
    failed = [f"{job} (see results.csv)" for job in result.failed]
    failed += [f"{name}: {why}" for name, why in failed_side.items()]
    return summary | {
        "report": str(out / "report" / "index.html"),
        "failed": failed,
        "wall_s": time.perf_counter() - t0,
    }


def _partial(out: Path, spec: CompareSpec) -> Path:
    """``DIR.partial``, where the demo is built: an interrupted demo's work to go on from, or new.

    The work of another size of demo there (``--quick`` or not: another number of compare
    jobs) is discarded, with a warning; a folder there that is no compare's is refused (one
    line, nothing changed).

    Raises:
        OutputError: ``DIR.partial`` exists and is not a compare folder.
    """
    import warnings

    from estwork.errors import DataWarning, OutputError
    from estwork.outputs import read_marker

    partial = out.with_name(out.name + ".partial")
    if not (partial.exists() or partial.is_symlink()):
        return partial  # the compare makes it
    marker = read_marker(partial) if partial.is_dir() and not partial.is_symlink() else None
    if marker is None or marker.get("kind") != "compare":
        msg = (
            f"{partial} (where the demo is built while it runs) is not the work of a demo; "
            "move it away or choose another -o"
        )
        raise OutputError(msg)
    if marker.get("jobs") != len(spec.logs) * len(spec.filters) * len(spec.strategies):
        msg = f"{partial}: the interrupted demo there was of another size; its work is discarded"
        warnings.warn(msg, DataWarning, stacklevel=2)
        shutil.rmtree(partial)
    return partial


def _finished(path: Path) -> bool:
    """Whether ``path`` is a finished estwork output (its marker written last, at its commit)."""
    from estwork.outputs import read_marker

    return path.is_dir() and not path.is_symlink() and read_marker(path) is not None


def _rows(result: CompareResult) -> list[dict[str, Any]]:
    return [{str(k): v for k, v in row.items()} for row in result.results.to_dict("records")]


def _reference_run(result: CompareResult, folder: Path) -> dict[str, Any] | None:
    """The compare's row of the tune's log, filter and strategy, with the log L of its innovations."""
    import math

    import pandas as pd

    from estwork.eval.likelihood import innovation_loglik

    log, filt, oosm = TUNE
    for row in _rows(result):
        if Path(str(row["log"])).stem == log and (row["filter"], row["oosm"]) == (filt, oosm):
            if row.get("status") not in ("ok", "diverged"):
                return None
            try:
                inn = pd.read_parquet(folder / "jobs" / str(row["job_id"]) / "innovations.parquet")
                row["loglik"] = innovation_loglik(inn)
            except (OSError, ValueError, KeyError):
                row["loglik"] = math.nan
            return row
    return None


def _summary(
    result: CompareResult,
    folder: Path,
    tasks: Sequence[SideTask],
    failed: Mapping[str, str],
    reference: Mapping[str, Any] | None,
) -> dict[str, Any]:
    summary = summarise(_rows(result))
    done = [t for t in tasks if t.name not in failed]
    tune = next((t for t in done if t.name == "tune"), None)
    summary["tune"] = summarise_tune(folder / tune.name, reference) if tune is not None else None
    summary["flights"] = summarise_flights([folder / t.name for t in done if t.name.startswith("flights/")])
    return summary


def _write_report(
    folder: Path,
    out: Path,
    tasks: Sequence[SideTask],
    summary: Mapping[str, Any],
    runs: Sequence[Path],
    reference: Mapping[str, Any] | None,
    *,
    quick: bool,
) -> None:
    """``folder/report/``: the comparison, the tuning and the flights, then every run."""
    from estwork.report.build import ReportSection, write_report
    from estwork.report.sections import flight_section, tune_section

    sections: list[ReportSection] = []
    shown = {t.name: t.shown(out) for t in tasks}
    if summary.get("tune") is not None:
        sections.append(
            tune_section(
                folder / "tune",
                reference=TUNING,
                reference_run=reference,
                command=shown["tune"],
            )
        )
    flights = [t.name for t in tasks if t.name.startswith("flights/") and (folder / t.name).is_dir()]
    if flights:
        sections.append(flight_section([folder / f for f in flights], commands=[shown[f] for f in flights]))
    logs = ", ".join(QUICK_LOGS if quick else FULL_LOGS)
    intro = (
        f"The shipped simulated logs ({logs}: 100 Hz IMU, 10 Hz poses arriving 0.1 s late) through "
        f"{' and '.join(FILTERS)} with every delay strategy ({', '.join(STRATEGIES)}) and the noise of the "
        "simulator that made them; then a tuning fitted from the data alone, and closed-loop flights "
        "of the simulated hexacopter on the filter's estimate."
    )
    if runs:
        write_report(
            list(runs),
            folder / "report",
            title="estwork demo: filters, delay strategies, a tuning from the data, closed-loop flights",
            force=True,
            sections=sections,
            intro=intro,
        )


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``demo``."""
    p.add_argument("-o", "--out", type=Path, default=DEFAULT_OUT, help="output folder (default reports/demo)")
    p.add_argument(
        "--quick",
        action="store_true",
        help="figure8 alone instead of two logs (10 compare runs, the CI size)",
    )
    p.add_argument(
        "--jobs",
        type=bounded_int("jobs", 1, MAX_JOBS),
        default=2,
        metavar="N",
        help="replays in parallel (default 2; then the tune and the flights, two at a time)",
    )
    p.add_argument("--force", action="store_true", help="replace an existing demo folder")


def _change(gain: float) -> str:
    """``7.6x lower`` for a naive / reprocess RMSE ratio of 7.6, ``1.08x higher`` for 0.93."""
    return f"{gain:.1f}x lower" if gain >= 1 else f"{1 / gain:.2f}x higher"


def _cm(value: Any) -> str:
    return f"{100 * value:.2f} cm" if isinstance(value, float) else "n/a"


def _pct(value: Any) -> str:
    return f"{100 * value:.0f} %" if isinstance(value, float) else "n/a"


def _tune_line(t: Mapping[str, Any]) -> str:
    start, fitted, ref = t["start"], t["fitted"], t.get("reference") or {}
    return (
        f"tuning from the data ({t['filter']}/{t['oosm']} on {t['log']}, fitted on its innovations alone): "
        f"online position RMSE {_cm(start.get('position_rmse_m'))} with the filter's defaults, "
        f"{_cm(fitted.get('position_rmse_m'))} fitted, {_cm(ref.get('position_rmse_m'))} with the "
        f"simulator's noise; NEES in band {_pct(start.get('nees_in_band_fraction'))} -> "
        f"{_pct(fitted.get('nees_in_band_fraction'))}"
    )


def _score(value: Any, spec: str, unit: str) -> str:
    return f"{value:{spec}} {unit}" if isinstance(value, float) else "n/a"


def _flight_line(flights: Mapping[str, Any]) -> str:
    parts = []
    for f in flights.values():
        seed = f["seed_scores"]
        shown = [
            f"{name} {_score(f[key], spec, unit)} ({_score(seed[key], spec, unit)})"
            for key, name, spec, unit in (
                ("settling_time_s", "settling", ".2f", "s"),
                ("position_rms_m", "position RMS", ".4f", "m"),
                ("angular_velocity_rms_radps", "ω RMS", ".4f", "rad/s"),
            )
        ]
        parts.append(f"{f['scenario']} on {f['flown_on']}: {', '.join(shown)}")
    return "closed-loop flights (the seed team's scores in brackets): " + "; ".join(parts)


def run(args: argparse.Namespace) -> int:
    """Run the demo and print where the report is and the numbers that matter."""
    from estwork.cli import command_line, progress_enabled

    s = run_demo(
        args.out,
        quick=args.quick,
        workers=args.jobs,
        force=args.force,
        command=command_line(args),
        progress=progress_enabled(args),
    )
    print(f"report: {s['report']}", file=sys.stdout)
    print(
        f"best online position RMSE: {_cm(s['best_position_rmse_m'])} ({s['best_run']}, "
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
    print(
        f"NEES (position, velocity) inside its 95 % band: {_pct(s['nees_in_band_fraction'])} of steps for "
        "the best run (about 95 % when the filter's covariance is honest)",
        file=sys.stdout,
    )
    ratios = s["strategy_rmse_vs_reprocess"]
    if ratios:
        shown = ", ".join(f"{name} {r:.2f}x" for name, r in ratios.items())
        print(
            "other delay strategies, online position RMSE / reprocess's (median over logs and filters): "
            + shown,
            file=sys.stdout,
        )
    if s["tune"] is not None:
        print(_tune_line(s["tune"]), file=sys.stdout)
    if s["flights"]:
        print(_flight_line(s["flights"]), file=sys.stdout)
    if s["failed"]:
        print(f"failed: {'; '.join(s['failed'])}", file=sys.stdout)
    return 0
