"""``estwork fly SCENARIO --filter F --oosm S -o RUN``: a closed-loop flight on the estimate.

The simulator flies the scenario (:func:`estwork.sim.closed_loop.fly`): the attitude loop on the
IMU, the position loop on the online estimate of ``F`` behind the delay strategy ``S``
(:class:`estwork.replay.live.LiveEstimator`, the replay's own stepper and recorders), or on the
true state with ``--on-truth``.

Gains: ``--gains`` (a shipped name or a TOML path); by default the scenario's shipped gain file,
``<scenario>_<filter>_<oosm>.toml`` when it exists and the position loop flies on that
estimator, else ``<scenario>.toml``, else the scenario's own controller table.

Filter tuning: ``--config`` (a tuning TOML), by default the shipped C3-simulator tuning
(``euroc_c3_sim.toml``); the scenario's pose-mount lever arm and the hover start (initial
position, zero velocity, the IMU's nominal accelerometer offset) fill what the tuning leaves
empty.  The run writes the resolved tuning as ``tuning.toml``, so
``estwork replay RUN/log --filter F --oosm S --config RUN/tuning.toml`` replays the flight.

A flight stops early (and keeps what was flown) on a non-finite state, the position more than
:data:`MAX_POSITION_ERROR_M` from the reference, the rotors at their limit for
:data:`MAX_SATURATION_S`, or an estimator failure.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from estwork.cli.options import MAX_SIM_DURATION_S, MIN_SIM_DURATION_S, positive_seconds, seed

if TYPE_CHECKING:
    from estwork.filters.tuning import Tuning
    from estwork.sim.params import ScenarioParams
    from estwork.typing import FloatArray

__all__ = [
    "FLIGHT_KIND",
    "MAX_POSITION_ERROR_M",
    "MAX_SATURATION_S",
    "add_arguments",
    "default_gains",
    "divergence_check",
    "flight_tuning",
    "run",
]

FLIGHT_KIND = "flight"
"""Marker kind of a flight folder."""

MAX_POSITION_ERROR_M = 10.0
"""A flight farther than this from its reference [m] has diverged."""

MAX_SATURATION_S = 1.0
"""A flight with a rotor at its speed limit this long without a break [s] has diverged."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``fly``."""
    p.add_argument("scenario", help="shipped scenario (t3_1_hover, t3_2_wind, t3_3_gust …) or TOML")
    p.add_argument("--filter", default="ekf", help="filter the position loop flies on (ekf, eskf, ukf …)")
    p.add_argument(
        "--oosm",
        default="reprocess",
        help="delay strategy: naive, drop, reprocess, horizon, larsen or retrodict",
    )
    p.add_argument(
        "--config", type=Path, help="filter tuning TOML (default: the shipped C3 simulator tuning)"
    )
    p.add_argument(
        "--gains",
        help="controller gain file: shipped name or TOML path (default: the scenario's shipped file)",
    )
    p.add_argument("--on-truth", action="store_true", help="fly the position loop on the true state")
    p.add_argument("--seed", type=seed, help="noise seed (default: the scenario's)")
    p.add_argument(
        "--duration",
        type=positive_seconds(MIN_SIM_DURATION_S, MAX_SIM_DURATION_S),
        metavar="S",
        help="flight length [s] (default: the scenario's)",
    )
    p.add_argument("-o", "--out", type=Path, required=True, help="flight folder to write")
    p.add_argument("--force", action="store_true", help="replace an existing flight folder")


def default_gains(scenario: str, estimator: str | None) -> str | None:
    """The shipped gain file a flight of ``scenario`` uses without ``--gains``.

    Args:
        scenario: Scenario name (``t3_1_hover``).
        estimator: ``filter_oosm`` (``ekf_reprocess``) for a flight on the estimate, None on truth.

    Returns:
        ``<scenario>_<estimator>`` when shipped, else ``<scenario>`` when shipped, else None.
    """
    from importlib.resources import files

    shipped = files("estwork") / "control" / "gains"
    names = ([f"{scenario}_{estimator}"] if estimator else []) + [scenario]
    return next((n for n in names if (shipped / f"{n}.toml").is_file()), None)


def flight_tuning(sc: ScenarioParams, filter_name: str, config: Path | None) -> Tuning:
    """The filter tuning of a flight: ``config`` (or the C3 tuning), lever arm and hover start filled in."""
    from dataclasses import replace
    from importlib.resources import files

    from estwork.filters.tuning import InitialTuning, load_tuning

    tuning = load_tuning(str(config or files("estwork") / "filters" / "tunings" / "euroc_c3_sim.toml"))
    if not tuning.lever_arm_m:
        tuning = tuning.with_lever_arm(sc.pose.p_bs_m)
    if not tuning.initial.x0 and filter_name in ("ekf", "ekf-lever", "ukf"):
        x0 = (*sc.initial_position_m, 0.0, 0.0, 0.0, *sc.imu.accel_offset_mps2)
        p0 = (1e-4,) * 6 + (1e-2,) * 3
        tuning = replace(tuning, initial=InitialTuning(x0=x0, p0_var=p0))
    return tuning


def divergence_check(
    max_rotor_speed_radps: float, dt_s: float
) -> Callable[[float, FloatArray, FloatArray], str | None]:
    """The flight's stop check: non-finite state, far from the reference, rotors saturated too long.

    Args:
        max_rotor_speed_radps: The rotors' speed limit [rad/s].
        dt_s: Period between calls [s].

    Returns:
        ``(t_s, state, p_ref_w) -> cause or None`` for :func:`estwork.sim.closed_loop.fly`.
    """
    saturated = [0]
    limit = round(MAX_SATURATION_S / dt_s)

    def check(t_s: float, s: FloatArray, p_ref_w: FloatArray) -> str | None:
        del t_s
        if not np.all(np.isfinite(s)):
            return "the state is not finite"
        err = float(np.linalg.norm(s[0:3] - p_ref_w))
        if err > MAX_POSITION_ERROR_M:
            return f"position {err:.2f} m from the reference (limit {MAX_POSITION_ERROR_M:g} m)"
        saturated[0] = saturated[0] + 1 if np.any(s[13:] >= 0.999 * max_rotor_speed_radps) else 0
        if saturated[0] >= limit:
            return f"rotors saturated for {MAX_SATURATION_S:g} s"
        return None

    return check


def _scores_dict(s: Any) -> dict[str, float | None]:
    return dict(s.as_dict()) if s is not None else {}


def run(args: argparse.Namespace) -> int:
    """Fly, score and write the flight folder."""

    from estwork.cli import command_line, progress_enabled
    from estwork.cli.simulate import scenario_from_args
    from estwork.config import dump_toml, to_mapping
    from estwork.control.gain_files import ControlGains, load_gains
    from estwork.control.scores import SEED_SCORES
    from estwork.errors import EstworkError
    from estwork.eval import metrics, with_nees
    from estwork.eval.metrics import truth_at_estimates
    from estwork.filters import make_filter, names
    from estwork.filters.tuning import GateTuning
    from estwork.io import save
    from estwork.io.progress import progress_bar
    from estwork.oosm import Gate, make_strategy, pick_options
    from estwork.oosm.registry import STRATEGIES
    from estwork.outputs import atomic_dir, check_output
    from estwork.replay.estimates import Estimates
    from estwork.replay.live import LiveEstimator
    from estwork.replay.recorders import CompensatedRecorder, InnovationRecorder, OnlineRecorder
    from estwork.replay.stats import ReplayStats
    from estwork.sim.closed_loop import fly

    inputs = [Path(p) for p in (args.scenario, args.config, args.gains) if p and Path(p).exists()]
    check_output(args.out, inputs=inputs, force=args.force, kind=FLIGHT_KIND)
    if not args.on_truth:
        if args.filter not in names():
            make_filter(args.filter)  # raises with the valid names
        if args.oosm not in STRATEGIES:
            pick_options(args.oosm, {})  # raises with the valid names
        # a strategy refuses a filter it cannot drive (larsen on a UKF) before anything runs
        make_strategy(args.oosm, make_filter(args.filter), Gate(GateTuning()))
    sc = scenario_from_args(args)
    gains_name = args.gains or default_gains(sc.name, None if args.on_truth else f"{args.filter}_{args.oosm}")
    gains = load_gains(gains_name) if gains_name else ControlGains(controller=sc.controller)
    n_imu = round(sc.duration_s * sc.imu.rate_hz)
    dt_ns = round(1e9 / sc.imu.rate_hz)
    config: dict[str, Any] = {
        "command": command_line(args),
        "scenario": sc.name,
        "seed": sc.seed,
        "duration_s": sc.duration_s,
        "on_truth": bool(args.on_truth),
        "gains_file": gains_name or "(scenario controller)",
        "gains": to_mapping(gains),
    }
    live: LiveEstimator | None = None
    tuning = None
    if not args.on_truth:
        tuning = flight_tuning(sc, args.filter, args.config)
        options = pick_options(args.oosm, {"horizon_s": 2.0, "tolerance_s": 0.02})  # replay's defaults
        filt = make_filter(args.filter, tuning)
        imu_t_ns = sc.start_time_ns + np.arange(1, n_imu + 1, dtype=np.int64) * dt_ns
        online = OnlineRecorder(filt, imu_t_ns, keep_pv_cov=True)
        innovations = InnovationRecorder(round(sc.duration_s * sc.pose.rate_hz) + 1)
        compensated = CompensatedRecorder(filt)
        live = LiveEstimator(
            filt,
            args.oosm,
            np.array(tuning.initial.x0, dtype=np.float64) if tuning.initial.x0 else filt.estimate().x,
            np.diag(tuning.initial.p0_var) if tuning.initial.p0_var else filt.estimate().P,
            gate=tuning.gate,
            strategy_options=to_mapping(options),
            recorders=(online, innovations, compensated),
        )
        config |= {"filter": args.filter, "oosm": args.oosm, "tuning": to_mapping(tuning)}
    max_w = sc.vehicle.max_rotor_speed_radps
    tick, close = progress_bar(n_imu, progress_enabled(args), f"fly {sc.name}")
    try:
        result = fly(sc, gains, estimator=live, tick=tick, stop=divergence_check(max_w, 1.0 / sc.imu.rate_hz))
    finally:
        close()
    flight, log = result.sim.flight, result.sim.log
    result_metrics: dict[str, Any] = {"scenario": sc.name, **_scores_dict(result.scores)}
    s0 = SEED_SCORES.get(sc.name)
    if s0 is not None:
        result_metrics["seed_scores"] = s0.as_dict()
    if result.stopped is not None:
        result_metrics["diverged"] = result.stopped
    est: Estimates | None = None
    if live is not None and live.replayer is not None:
        live.replayer.finish()
        c = live.replayer.strategy.counts
        stats = ReplayStats(
            imu_steps=live.replayer.steps,
            updates_applied=c.applied,
            updates_gated=c.gated,
            updates_dropped=c.dropped,
            updates_too_late=c.too_late + live.before_start,
            reprocessed_steps=c.reprocessed_steps,
        )
        produces = STRATEGIES[args.oosm].produces_compensated
        est = Estimates(
            online.frame(),
            innovations.frame(),
            stats,
            live.filt.name,
            args.oosm,
            compensated.frame() if produces else None,
            online.pv_cov(),
        )
        est = with_nees(est, log.truth)
        result_metrics |= {"estimation": metrics(est, log.truth)}
    with atomic_dir(
        args.out,
        FLIGHT_KIND,
        marker={"scenario": sc.name, **({"diverged": result.stopped} if result.stopped else {})},
    ) as tmp:
        flight.to_parquet(tmp / "flight.parquet")
        save(log, tmp / "log", format="parquet")
        (tmp / "config.toml").write_text(dump_toml(config), encoding="utf-8")
        strict = _strict_json(result_metrics)
        (tmp / "metrics.json").write_text(
            json.dumps(strict, indent=1, sort_keys=True, default=_json_default, allow_nan=False) + "\n",
            encoding="utf-8",
        )
        if tuning is not None:
            (tmp / "tuning.toml").write_text(dump_toml(to_mapping(tuning)), encoding="utf-8")
        if est is not None:
            est.states.to_parquet(tmp / "estimates.parquet")
            est.innovations.to_parquet(tmp / "innovations.parquet")
            if est.filtered is not None:
                est.filtered.to_parquet(tmp / "estimates_filtered.parquet")
            if log.truth is not None:
                truth_at_estimates(log.truth, est.states.index).to_parquet(tmp / "truth_at_estimates.parquet")
    mode = "truth" if args.on_truth else f"{args.filter}/{args.oosm}"
    if result.stopped is not None:
        msg = f"flight {sc.name} on {mode} diverged {result.stopped}; what was flown is in {args.out}"
        raise EstworkError(msg)
    print(f"{args.out}: {sc.name} on {mode}: {_score_line(result_metrics, s0)}")
    return 0


def _fmt(v: float | None, unit: str) -> str:
    digits = 2 if unit == "s" else 4
    return "—" if v is None or not math.isfinite(v) else f"{v:.{digits}f} {unit}"


def _score_line(m: dict[str, Any], s0: Any) -> str:
    """``position RMS … (seed …), ω RMS … (seed …), settling … (seed …)``."""
    parts = []
    for key, name, unit in (
        ("position_rms_m", "position RMS", "m"),
        ("angular_velocity_rms_radps", "ω RMS", "rad/s"),
        ("settling_time_s", "settling", "s"),
    ):
        seed_v = None if s0 is None else getattr(s0, key)
        parts.append(f"{name} {_fmt(m.get(key), unit)} (seed {_fmt(seed_v, unit)})")
    return ", ".join(parts)


def _strict_json(value: object) -> object:
    """Non-finite floats become None (a settling time never reached, an empty window): strict JSON."""
    if isinstance(value, dict):
        return {k: _strict_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_strict_json(v) for v in value]
    if isinstance(value, float | np.floating) and not math.isfinite(float(value)):
        return None
    return value


def _json_default(obj: object) -> object:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return str(obj)
