"""``estwork tune LOG... --filter F --oosm S [--params a,b] [--config START.toml] -o DIR``.

``--backend fast`` scores the points of each gradient (and of the curvature) in one
batched kernel pass where the filter has one (``ekf`` with ``naive`` or ``drop``);
``--executor dask [--scheduler tcp://HOST:8786]`` spreads them over a Dask cluster
(a ``LocalCluster`` of ``--jobs`` workers when no address is given).  The fit is the
same either way.

Fits noise values by the innovation likelihood of the replays (no truth used) and
writes ``DIR/tuning.toml`` (for ``--config``), ``DIR/fit.json``,
``DIR/evaluations.csv`` and ``DIR/index.html`` + ``DIR/figures/``.  While it runs,
the evaluations are appended to ``DIR.partial/evaluations.csv`` (beside ``DIR``);
the same command run again after an interruption resumes from them, and the
partial folder is removed once ``DIR`` is complete.
"""

from __future__ import annotations

import argparse
import copy
import os
from pathlib import Path
from typing import Any

from estwork.cli.info import add_log_options
from estwork.cli.names import add_filter_option, add_strategy_option
from estwork.cli.options import BACKEND_CHOICES, MAX_JOBS, StoreOnce, bounded_int, positive_seconds, vector3

__all__ = ["add_arguments", "run"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``tune``."""
    p.add_argument("logs", nargs="+", metavar="LOG", help="logs to fit on (their likelihoods add up)")
    add_filter_option(p)
    add_strategy_option(p)
    p.add_argument(
        "--params",
        help="comma-separated values to fit: accel_noise, gyro_noise, accel_bias_rw, gyro_bias_rw, "
        "lever_arm_rw, position_std, orientation_std, stamp_jitter (or their tuning field names); "
        "default: ekf, ukf: accel_noise,accel_bias_rw,position_std; eskf, ukf-eskf: "
        "accel_noise,gyro_noise,accel_bias_rw,gyro_bias_rw",
    )
    p.add_argument(
        "--config", type=Path, help="starting tuning TOML (else the data's description and defaults)"
    )
    p.add_argument("-o", "--out", type=Path, required=True, help="tune folder to write")
    p.add_argument(
        "--force",
        action="store_true",
        help="replace an existing tune folder; discard an interrupted tune's evaluations of another problem",
    )
    p.add_argument(
        "--lever-arm",
        type=vector3("metres"),
        action=StoreOnce,
        metavar="X,Y,Z",
        help="sensor origin in the body p_bs [m] (every log)",
    )
    p.add_argument(
        "--init", choices=("truth", "data"), help="initial state from the first truth sample or the data"
    )
    p.add_argument("--horizon", type=float, default=2.0, metavar="S", help="reprocess history [s]")
    p.add_argument(
        "--drop-tolerance", type=float, default=0.02, metavar="S", help="drop: oldest accepted lag [s]"
    )
    p.add_argument(
        "--max-iterations",
        type=bounded_int("max-iterations", 1, 10_000),
        default=40,
        help="optimiser iterations (L-BFGS-B)",
    )
    p.add_argument(
        "--window-s",
        type=positive_seconds(1.0, 3600.0),
        metavar="S",
        help="fit on the S seconds of each log with the most motion (faster; before/after are on it too)",
    )
    p.add_argument(
        "--backend",
        choices=BACKEND_CHOICES,
        default="filterpy",
        help="replay backend (filterpy, fast, auto); fast/auto score each gradient's points in one "
        "batched kernel pass where the filter has one",
    )
    p.add_argument(
        "--executor",
        choices=("local", "dask"),
        default="local",
        help="where each gradient's points are scored",
    )
    p.add_argument(
        "--scheduler", metavar="ADDR", help="Dask scheduler, tcp://HOST:8786 (default: a LocalCluster)"
    )
    p.add_argument(
        "--jobs",
        "-j",
        type=bounded_int("jobs", 1, MAX_JOBS),
        default=2,
        metavar="N",
        help="LocalCluster workers (--executor dask)",
    )
    add_log_options(p)


def _summary_runs(est: Any, truth: Any) -> dict[str, float]:
    from estwork.eval import metrics, with_nees
    from estwork.eval.likelihood import innovation_loglik

    scored = with_nees(est, truth)
    m = metrics(scored, truth)
    out = {"loglik": innovation_loglik(est.innovations)}
    for key in ("nis_mean", "nis_in_band_fraction", "position_rmse_m", "nees_mean", "nees_in_band_fraction"):
        value = m.get(key)
        if isinstance(value, float | int):
            out[key] = float(value)
    return out


def _no_effect(objective: Any, theta: Any, theta0: Any, params: tuple[str, ...]) -> list[str]:
    """The parameters the fit left at their start whose doubling leaves ``−log L`` exactly as it is."""
    import math

    import numpy as np

    idle = [i for i in range(len(params)) if theta[i] == theta0[i]]
    if not idle:
        return []
    here = objective(theta)
    out = []
    for i in idle:
        probe = np.array(theta, dtype=np.float64)
        probe[i] += math.log(2.0)
        if objective(probe) == here:
            out.append(params[i])
    return out


def _check_resumed(objective: Any, evals_path: Path, *, force: bool) -> None:
    """Refuse to resume evaluations whose best one does not reproduce (``--force``: start over).

    Raises:
        ConfigError: The best evaluation read back scores differently now, without ``--force``.
    """
    import warnings

    from estwork.errors import ConfigError, DataWarning

    if not objective.resumed:
        return
    bad = objective.unreproduced()
    if bad is None:
        return
    row, stored, now = bad
    what = (
        f"{evals_path}: evaluation {row} does not reproduce (−log L {stored:.10g} stored, {now:.10g} "
        "now): the file was edited, or written by another problem or estwork version"
    )
    if not force:
        msg = f"{what}; add --force to discard its evaluations and start again"
        raise ConfigError(msg)
    warnings.warn(f"tune: --force: {what}; its evaluations are discarded", DataWarning, stacklevel=1)
    objective.discard()


def _held_evaluations(path: Path) -> int:
    """Rows of an ``evaluations.csv`` (0 when there is none, or it is not text: nothing to keep)."""
    try:
        return max(len(path.read_text(encoding="utf-8").splitlines()) - 1, 0) if path.is_file() else 0
    except (UnicodeDecodeError, OSError):
        return 0


_PARTIAL_FILES = frozenset({"inputs.json", "evaluations.csv"})
"""What ``DIR.partial`` holds: the problem's identity and the evaluations so far."""


def _problem_digest(logs: list[Any]) -> str:
    """SHA-256 of what the evaluations depend on: each log's streams as loaded and its resolved tuning.

    A resume reuses the evaluations only for the same digest: another log content, time
    offset, lever arm, topic, config content or data description changes it.
    """
    import hashlib
    import json

    import pandas as pd

    from estwork.config import to_mapping

    h = hashlib.sha256()
    for item in logs:
        log = item.log
        for frame in (log.imu, *log.poses.values(), log.truth):
            if frame is None:
                h.update(b"none")
                continue
            h.update(json.dumps([str(c) for c in frame.columns]).encode())
            h.update(pd.util.hash_pandas_object(frame, index=True).to_numpy().tobytes())
        h.update(json.dumps(to_mapping(item.tuning), sort_keys=True, default=str).encode())
    return h.hexdigest()


def _starting_replays(
    logs: list[Any], params: tuple[str, ...], theta0: Any, options: Any, args: argparse.Namespace
) -> dict[str, Any]:
    """Each log's replay with the starting tuning (as :meth:`Objective.run` makes it), by log name.

    A log whose replay diverges is left out (the fit scores it with its penalty and moves away);
    the summary's "start" column reuses the others.

    Raises:
        DataError: A log whose replay fuses no pose update (nothing to fit), naming the log and
            the strategy's options.
    """
    from estwork.errors import DataError
    from estwork.replay import DivergenceError, replay
    from estwork.tune.params import apply_params

    starts: dict[str, Any] = {}
    for item in logs:
        try:
            est = replay(
                item.log,
                args.filter,
                args.oosm,
                apply_params(item.tuning, params, theta0),
                init=args.init,
                strategy_options=options,
                backend=args.backend,
            )
        except DivergenceError:
            continue  # the fit scores it with its penalty and moves away
        inn = est.innovations
        if not len(inn) or not bool(inn["accepted"].to_numpy(dtype=bool).any()):
            why = f" (--drop-tolerance {args.drop_tolerance} s)" if args.oosm == "drop" else ""
            msg = (
                f"{item.name}: the replay with --oosm {args.oosm}{why} and the starting tuning fuses no "
                "pose update, so its likelihood does not depend on the noise: nothing to fit; choose "
                "another --oosm (reprocess fuses late poses) or check the pose stream with `estwork info`"
            )
            raise DataError(msg)
        starts[item.name] = est
    return starts


def _read_identity(path: Path) -> Any:
    """The identity a partial tune recorded (None when it is unreadable)."""
    import json

    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def run(args: argparse.Namespace) -> int:
    """Load the logs, fit, and write the tune folder."""
    import json
    import math
    import shutil
    import warnings

    import numpy as np

    from estwork.cli import command_line, progress_enabled
    from estwork.cli.info import load_selected
    from estwork.cli.replay import resolve_args_tuning
    from estwork.compare.executor import DaskPool, check_executor
    from estwork.errors import ConfigError, DataError, DataWarning
    from estwork.filters import make_filter, names
    from estwork.io.progress import progress_bar
    from estwork.oosm import pick_options
    from estwork.outputs import atomic_dir, check_output
    from estwork.tune import Objective, TuneLog, default_params, fit, parse_params
    from estwork.tune.output import factor_text, tuning_text, write_figures, write_index
    from estwork.tune.params import PARAMETERS, param_values
    from estwork.tune.window import log_window

    if args.filter not in names():
        make_filter(args.filter)  # raises with the valid names
    params = parse_params(args.params) if args.params is not None else default_params(args.filter)
    check_executor(args.executor, args.jobs, args.scheduler)
    seen: dict[Path, str] = {}
    for path in args.logs:
        key = Path(path).resolve()
        if key in seen:
            msg = (
                f"log {path!r} is given twice (as {seen[key]!r} before): each log counts once in the "
                "likelihood, a repeated one would double its weight and shrink the ×/÷ factors; give it once"
            )
            raise ConfigError(msg)
        seen[key] = path
    out = Path(args.out)
    check_output(out, inputs=[Path(p) for p in args.logs], force=args.force, kind="tune")
    logs: list[TuneLog] = []
    provenance: dict[str, str] = {}
    for i, path in enumerate(args.logs):
        ns = copy.copy(args)
        ns.log, ns.gate = path, False
        log = load_selected(ns)
        if not len(log.pose):
            where = f" on {log.meta.pose_topic}" if log.meta.pose_topic else " (no pose topic)"
            msg = (
                f"{path}: the log holds no pose measurements{where}; tune fits the innovations of "
                "the pose updates: choose the pose stream with --pose-topic (`estwork info` lists them)"
            )
            raise DataError(msg)
        resolved = resolve_args_tuning(ns, log)
        if args.window_s is not None:
            log = log_window(log, args.window_s)
        logs.append(TuneLog(str(path), log, resolved.tuning))
        if i == 0:
            provenance = resolved.provenance
    start = param_values(logs[0].tuning, params)
    if not np.all(start > 0):
        bad = [PARAMETERS[n] for n, v in zip(params, start, strict=True) if not v > 0]
        msg = f"--params: {bad} start at 0; give a positive starting value with --config"
        raise ConfigError(msg)
    theta0 = np.log(start)
    options = pick_options(args.oosm, {"horizon_s": args.horizon, "tolerance_s": args.drop_tolerance})
    starts = _starting_replays(logs, params, theta0, options, args)
    partial = out.parent / f"{out.name}.partial"
    own = partial.is_dir() and not partial.is_symlink()
    entries = sorted(partial.iterdir()) if own else []
    foreign = [e.name for e in entries if e.name not in _PARTIAL_FILES or not e.is_file() or e.is_symlink()]
    if (partial.exists() or partial.is_symlink()) and (not own or foreign):
        what = "is a link" if partial.is_symlink() else "is not a folder"
        if foreign:
            what = f"holds {foreign[0]!r}"
        msg = (
            f"{partial} (where tune keeps its evaluations while it runs) {what}, which tune did not "
            "write; move it away or choose another -o"
        )
        raise ConfigError(msg)
    partial.mkdir(parents=True, exist_ok=True)
    identity = {
        "logs": [os.path.abspath(p) for p in args.logs],
        "filter": args.filter,
        "oosm": args.oosm,
        "params": list(params),
        "config": os.path.abspath(args.config) if args.config else None,
        "init": args.init,
        "window_s": args.window_s,
        "theta0": [float(t) for t in theta0],
        "backend": args.backend,
        "strategy_options": repr(options),
        "problem_sha256": _problem_digest(logs),
    }
    ident_path, evals_path = partial / "inputs.json", partial / "evaluations.csv"
    earlier = _read_identity(ident_path) if ident_path.is_file() else None
    if earlier != identity:
        held = _held_evaluations(evals_path)
        if held > 0 and not args.force:  # an interrupted tune's work is never thrown away unasked
            changed = [k for k in identity if not isinstance(earlier, dict) or earlier.get(k) != identity[k]]
            which = (
                f"a tune whose record {ident_path.name} is missing, so of no known problem"
                if earlier is None
                else f"an interrupted tune of a different problem (changed: {', '.join(changed)})"
            )
            msg = (
                f"{evals_path} holds {held} evaluation(s) of {which}; run that tune's command again "
                "to resume it, or add --force to discard them and start this one"
            )
            raise ConfigError(msg)
        if held > 0:
            msg = f"tune: --force: discarding the {held} evaluation(s) of a different problem in {evals_path}"
            warnings.warn(msg, DataWarning, stacklevel=1)
        evals_path.unlink(missing_ok=True)
    ident_path.write_text(json.dumps(identity, indent=1) + "\n")
    enabled = progress_enabled(args)
    tick, close = progress_bar(args.max_iterations * (len(params) + 1), enabled, f"tune {args.filter}")
    pool = DaskPool(args.scheduler, args.jobs) if args.executor == "dask" else None
    objective = Objective(
        logs,
        args.filter,
        args.oosm,
        params,
        evaluations=evals_path,
        init=args.init,
        strategy_options=options,
        backend=args.backend,
        on_eval=lambda _k, _f: tick(1),
        pool=pool,
    )
    _check_resumed(objective, evals_path, force=args.force)
    try:
        if pool is None:
            result = fit(objective, theta0, max_iterations=args.max_iterations)
        else:
            with pool:
                result = fit(objective, theta0, max_iterations=args.max_iterations)
    finally:
        close()
        objective.pool = None  # the summary's replays below run here
    inert = _no_effect(objective, result.theta, result.theta0, params)
    summary_logs: dict[str, Any] = {}
    nis: dict[str, tuple[Any, Any]] = {}
    for item in logs:
        before = starts[item.name] if item.name in starts else objective.run(item, result.theta0)
        after = objective.run(item, result.theta)
        summary_logs[item.name] = {
            "start": _summary_runs(before, item.log.truth),
            "fitted": _summary_runs(after, item.log.truth),
        }
        nis[item.name] = (before.innovations, after.innovations)
    fitted = objective.tuning_for(logs[0], result.theta)
    summary: dict[str, Any] = {
        "command": command_line(args),
        "filter": args.filter,
        "oosm": args.oosm,
        "backend": args.backend,
        "window_s": args.window_s,
        "executor": args.executor,
        "parameters": [
            {
                "name": n,
                "field": PARAMETERS[n],
                "start": math.exp(float(t0)),
                "fitted": float(v),
                "log_std": float(s),
                "factor": float(f),
                "at_bound": result.bound_of(n),
            }
            for n, t0, v, s, f in zip(
                params, result.theta0, result.values, result.std_theta, result.factor, strict=True
            )
        ],
        "fit": {
            "neg_loglik_start": result.neg_loglik0,
            "neg_loglik": result.neg_loglik,
            "iterations": result.iterations,
            "evaluations": result.evaluations,
            "replays": objective.replayed,
            "resumed_evaluations": objective.resumed,
            "converged": result.converged,
            "message": result.message,
            "hessian_log_params": result.hessian.tolist(),
        },
        "logs": summary_logs,
        "start_provenance": provenance,
    }
    header = f"estwork tune: {summary['command']}"
    with atomic_dir(
        out, "tune", marker={"filter": args.filter, "oosm": args.oosm, "logs": identity["logs"]}
    ) as tmp:
        (tmp / "tuning.toml").write_text(tuning_text(fitted, provenance, result, header), encoding="utf-8")
        shutil.copyfile(evals_path, tmp / "evaluations.csv")
        figures = write_figures(tmp, result, nis)
        write_index(tmp, summary, [tmp / "figures" / p.name for p in figures])
    shutil.rmtree(partial, ignore_errors=True)
    for n in inert:
        msg = (
            f"tune: {n} has no effect on the likelihood of this {args.filter} replay (doubling it changes "
            "nothing: the filter does not use it, or a [[sensors]] value overrides it); its value is the "
            "start's: leave it out of --params"
        )
        warnings.warn(msg, DataWarning, stacklevel=1)
    if not result.converged:
        msg = (
            f"tune: the fit stopped after {result.iterations} iterations without converging "
            f"({result.message}); the values are the best so far and their ×/÷ factors uncertain: "
            "run it again with a larger --max-iterations (and --force), or start it closer with --config"
        )
        warnings.warn(msg, DataWarning, stacklevel=1)
    for n in params:
        side = result.bound_of(n)
        if side:
            msg = (
                f"tune: {n} ended on the {side} bound of its search (×/÷ 1000 its start); "
                "the likelihood may rise beyond it: start it closer with --config"
            )
            warnings.warn(msg, DataWarning, stacklevel=1)
    parts = [
        f"{PARAMETERS[n].split('.')[1]} {v:.4g} ({factor_text(f)})"
        for n, v, f in zip(params, result.values, result.factor, strict=True)
    ]
    print(
        f"{out}: {args.filter}/{args.oosm}: -logL {result.neg_loglik0:.6g} -> {result.neg_loglik:.6g}; "
        + ", ".join(parts)
    )
    return 0
