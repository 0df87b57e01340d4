"""``estwork fly SCENARIO --filter F --oosm S -o RUN``: a closed-loop flight on the estimate.

The simulator flies the scenario (:func:`estwork.sim.closed_loop.fly`): the attitude loop on the
IMU, the position loop on the online estimate of ``F`` behind the delay strategy ``S``
(:class:`estwork.replay.live.LiveEstimator`, the replay's own stepper and recorders), or on the
true state with ``--on-truth``.

Gains: ``--gains`` (a shipped name or a TOML path); by default the scenario's shipped gain file,
``<scenario>_<filter>_<oosm>.toml`` when it exists and the position loop flies on that
estimator, else ``<scenario>.toml``, else the scenario's own controller table.

Filter tuning: ``--config`` (a tuning TOML), by default the scenario's shipped flight tuning of
that filter (``filters/tunings/flight_<scenario>_<filter>.toml``) when there is one, else the
C3-simulator tuning (``euroc_c3_sim.toml``); the scenario's pose-mount lever arm and the hover start (initial
position, zero velocity, the IMU's nominal accelerometer offset) fill what the tuning leaves
empty.  The run writes the resolved tuning as ``tuning.toml``, so
``estwork replay RUN/log --filter F --oosm S --config RUN/tuning.toml`` replays the flight.

A flight stops early (and keeps what was flown) on a non-finite state, the position more than
:data:`MAX_POSITION_ERROR_M` from the reference, the rotors at their limit for
:data:`MAX_SATURATION_S`, or an estimator failure.
"""

from __future__ import annotations

import argparse
import functools
import hashlib
import json
import math
import os
import re
import shutil
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from estwork.cli.names import DEFAULT_STRATEGY, add_filter_option, add_strategy_option
from estwork.cli.options import (
    MAX_SEED,
    MAX_SIM_DURATION_S,
    MIN_SIM_DURATION_S,
    bounded_int,
    positive_seconds,
    seed,
)

if TYPE_CHECKING:
    from estwork.control.gain_files import ControlGains
    from estwork.control.scores import ContestScores
    from estwork.filters.tuning import Tuning
    from estwork.sim.params import ScenarioParams
    from estwork.typing import FloatArray

__all__ = [
    "FLIGHTS_KIND",
    "FLIGHT_KIND",
    "MAX_POSITION_ERROR_M",
    "MAX_SATURATION_S",
    "MAX_SEEDS",
    "add_arguments",
    "default_flight_tuning",
    "default_gains",
    "divergence_check",
    "flight_gains",
    "flight_scenario",
    "flight_tuning",
    "run",
]

FLIGHT_KIND = "flight"
"""Marker kind of a flight folder."""

FLIGHTS_KIND = "flights"
"""Marker kind of a folder of several seeds' flights (``--seeds``)."""

MAX_SEEDS = 100
"""Most seeds one ``fly --seeds`` takes."""

MAX_POSITION_ERROR_M = 10.0
"""A flight farther than this from its reference [m] has diverged."""

MAX_SATURATION_S = 1.0
"""A flight with a rotor at its speed limit this long without a break [s] has diverged."""


DEFAULT_FILTER = "ekf"
"""``fly --filter``'s default."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``fly``."""
    p.add_argument(
        "scenario", nargs="?", help="shipped scenario (t3_1_hover, t3_2_wind, t3_3_gust …) or TOML"
    )
    p.add_argument(
        "--from",
        dest="from_log",
        type=Path,
        metavar="LOG",
        help="re-fly the scenario (reference, wind, duration, seed) recorded by a flight folder or a "
        "simulated Log folder, with this estimator in the loop",
    )
    add_filter_option(
        p, default=DEFAULT_FILTER, help_text="filter the position loop flies on (ekf, eskf, ukf …)"
    )
    add_strategy_option(p)
    p.add_argument(
        "--config", type=Path, help="filter tuning TOML (default: the shipped C3 simulator tuning)"
    )
    p.add_argument(
        "--controller",
        "--gains",
        dest="gains",
        metavar="C.toml",
        help="controller gain file: shipped name or TOML path (default: the scenario's shipped file)",
    )
    p.add_argument("--on-truth", action="store_true", help="fly the position loop on the true state")
    p.add_argument("--seed", type=seed, help="noise seed (default: the scenario's)")
    p.add_argument(
        "--seeds",
        type=bounded_int("--seeds", 1, MAX_SEEDS),
        metavar="N",
        help="fly N seeds (the seed, seed+1, …): RUN/seed-<s>/ each, mean and worst in RUN/metrics.json",
    )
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


def default_flight_tuning(scenario: str, filter_name: str) -> str:
    """The tuning file a flight of ``scenario`` on ``filter_name`` uses without ``--config``.

    A flight tuning trades the estimate's lag for its noise: in closed loop the estimate's
    10 Hz correction steps go through the position gains into the body rates, so a smoother
    estimate (less accelerometer noise and bias random walk than the sensor has) can fly
    better than the replay-consistent tuning.  How each shipped one was chosen is written in it.

    Returns:
        The path of ``flight_<scenario>_<filter>.toml`` when shipped, else of ``euroc_c3_sim.toml``.
    """
    from importlib.resources import files

    shipped = files("estwork") / "filters" / "tunings"
    own = shipped / f"flight_{scenario}_{filter_name}.toml"
    return str(own if own.is_file() else shipped / "euroc_c3_sim.toml")


def flight_tuning(sc: ScenarioParams, filter_name: str, config: Path | None) -> Tuning:
    """The filter tuning of a flight: ``config`` (or :func:`default_flight_tuning`), pose mount and
    hover start filled in.

    The pose mount (lever arm ``p_bs`` and rotation ``q_bs``) is the scenario's where the tuning
    leaves it empty, as ``replay`` takes it from a simulated log.

    The hover start, where the tuning gives no initial state: the scenario's initial position,
    zero velocity, identity attitude, the IMU's nominal accelerometer and gyro offsets (and the
    pose mount as lever arm), with variances 1e-4 (p [m²], v [m²/s²], θ [rad²], b_g [rad²/s²],
    lever arm [m²]) and 1e-2 (b_a [m²/s⁴]); a ``p0_var`` the tuning gives is kept.

    Raises:
        ConfigError: The tuning does not load, or its ``x0`` or ``p0_var`` does not fit the
            filter's layout (the check of ``estwork replay``, naming the file).
    """
    from dataclasses import replace

    from estwork.filters import make_filter
    from estwork.filters.tuning import InitialTuning, load_tuning
    from estwork.sim.sensors import sensor_rotation

    source = str(config) if config else default_flight_tuning(sc.name, filter_name)
    tuning = load_tuning(source)
    _check_initial(filter_name, tuning, source, sc.start_time_ns)
    if not tuning.lever_arm_m:
        tuning = tuning.with_lever_arm(sc.pose.p_bs_m)
    if not tuning.sensor_rotation_xyzw:  # the pose mount's rotation q_bs, as replay takes it from the log
        q_bs = sensor_rotation(sc.pose)
        tuning = replace(tuning, sensor_rotation_xyzw=tuple(float(v) for v in q_bs))
    if tuning.initial.x0:
        return tuning
    start = {
        "p": (sc.initial_position_m, 1e-4),
        "v": ((0.0, 0.0, 0.0), 1e-4),
        "ba": (sc.imu.accel_offset_mps2, 1e-2),
        "bg": (sc.imu.gyro_offset_radps, 1e-4),
        "l": (sc.pose.p_bs_m, 1e-4),
    }
    x0: list[float] = []
    p0: list[float] = []
    for name in make_filter(filter_name, tuning).state_names:
        if name in ("qx", "qy", "qz", "qw"):  # nominal attitude; its error δθ has three entries
            x0.append(1.0 if name == "qw" else 0.0)
            p0 += [1e-4] if name != "qw" else []
            continue
        values, var = start[name[:-1]]
        x0.append(float(values["xyz".index(name[-1])]))
        p0.append(var)
    return replace(tuning, initial=InitialTuning(x0=tuple(x0), p0_var=tuning.initial.p0_var or tuple(p0)))


def _check_initial(filter_name: str, tuning: Tuning, source: str, t0_ns: int) -> None:
    """Refuse an ``[initial]`` table that does not fit the filter, as ``estwork replay`` does.

    Calls replay's own :func:`~estwork.replay.init.initial_state` (``x0`` from the tuning; it reads
    no log then) and :func:`~estwork.replay.init.initial_covariance`.

    Raises:
        ConfigError: ``x0`` or ``p0_var`` of the wrong length; the message names ``source``.
    """
    from estwork.errors import ConfigError, FilterError
    from estwork.filters import make_filter
    from estwork.io.log import Log
    from estwork.io.schema import empty_imu, empty_pose
    from estwork.replay.init import initial_covariance, initial_state

    filt = make_filter(filter_name, tuning)
    try:
        if tuning.initial.x0:
            initial_state(filt, Log(empty_imu(), empty_pose()), tuning, None, t0_ns)
        initial_covariance(filt, tuning)
    except FilterError as err:
        msg = f"[initial] of tuning {source!r}: {err}; fix it, or leave x0 and p0_var out for the hover start"
        raise ConfigError(msg) from None


def flight_gains(sc: ScenarioParams, gains_name: str | None) -> ControlGains:
    """The controller gains of a flight: the gain file ``gains_name``, else the scenario's controller.

    Raises:
        ConfigError: The gain file does not load, or its ``controller.rate_hz`` is one the
            simulator cannot honour with the scenario's IMU rate (above it, or not dividing it).
    """
    from estwork.control.gain_files import ControlGains, gains_path, load_gains
    from estwork.errors import ConfigError
    from estwork.sim.params import ticks_per_sample

    if not gains_name:
        return ControlGains(controller=sc.controller)  # checked with the scenario
    gains = load_gains(gains_name)
    try:
        ticks_per_sample("controller.rate_hz", gains.controller.rate_hz, sc.imu.rate_hz)
    except ValueError as err:
        msg = f"Gain file {str(gains_path(gains_name))!r}: {err}"
        raise ConfigError(msg) from None
    return gains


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
    w_sat = 0.999 * max_rotor_speed_radps

    def check(t_s: float, s: FloatArray, p_ref_w: FloatArray) -> str | None:
        del t_s
        if not np.isfinite(s).all():
            return "the state is not finite"
        x, y, z = (s[0:3] - p_ref_w).tolist()
        err = math.sqrt(x * x + y * y + z * z)  # ‖p − p_ref‖, summed as np.linalg.norm sums
        if err > MAX_POSITION_ERROR_M:
            return f"position {err:.2f} m from the reference (limit {MAX_POSITION_ERROR_M:g} m)"
        saturated[0] = saturated[0] + 1 if max(s[13:].tolist()) >= w_sat else 0
        if saturated[0] >= limit:
            return f"rotors saturated for {MAX_SATURATION_S:g} s"
        return None

    return check


def _scores_dict(s: ContestScores | None) -> dict[str, Any]:
    """The scores' ``metrics.json`` keys, with ``settled`` and ``final_position_error_m``."""
    return {**s.as_dict(), **s.settling_dict()} if s is not None else {}


def flight_scenario(args: argparse.Namespace) -> ScenarioParams:
    """The scenario to fly: ``SCENARIO`` or the one ``--from LOG`` records, ``--seed``/``--duration`` applied.

    ``LOG`` is a flight folder (its ``scenario.toml``, or the scenario its ``log/`` records) or a
    log the simulator wrote (:func:`estwork.sim.scenario.scenario_of_log`).

    Raises:
        ConfigError: Neither or both of SCENARIO and ``--from``; a bad scenario or option.
        DataError: ``LOG`` does not load or records no scenario.
    """
    from estwork.cli.simulate import scenario_from_args
    from estwork.errors import ConfigError, DataError
    from estwork.io import load
    from estwork.outputs import read_marker
    from estwork.sim import load_scenario
    from estwork.sim.scenario import scenario_of_log

    if args.from_log is None:
        if args.scenario is None:
            msg = "fly needs a SCENARIO (t3_1_hover, t3_2_wind, t3_3_gust or a TOML file) or --from LOG"
            raise ConfigError(msg)
        return scenario_from_args(args)
    if args.scenario is not None:
        msg = f"give a SCENARIO ({args.scenario!r}) or --from LOG, not both"
        raise ConfigError(msg)
    path = Path(args.from_log)
    if not path.exists():
        msg = f"--from {str(path)!r}: no such log or flight folder"
        raise DataError(msg)
    marker = read_marker(path) if path.is_dir() else None
    if marker is not None and marker.get("kind") == FLIGHTS_KIND:
        msg = f"--from {str(path)!r} holds several seeds' flights; give one of its seed-<s> folders"
        raise DataError(msg)
    if marker is not None and marker.get("kind") == FLIGHT_KIND:
        if (path / SCENARIO_FILE).is_file():
            return scenario_from_args(args, load_scenario(path / SCENARIO_FILE))
        path = path / "log"
    return scenario_from_args(args, scenario_of_log(load(path, cache=False), str(args.from_log)))


SEED_NOTE_KEY = "seed_scores_note"
"""``metrics.json`` key of why a flight's scores do not compare with the seed team's."""


def _seed_comparison(sc: ScenarioParams) -> dict[str, Any]:
    """The seed team's figures of the task ``sc`` is named after, and whether ``sc`` is that task.

    Returns:
        ``{}`` for a scenario that is no contest task; else ``seed_scores``, ``contest_task``
        (false when ``sc`` differs from the shipped task in more than its noise seed and
        controller, e.g. a ``--duration`` that cuts or misses the disturbance) and, then,
        ``seed_scores_note`` saying what differs.
    """
    from estwork.control.scores import SEED_SCORES
    from estwork.sim.scenario import task_difference

    s0 = SEED_SCORES.get(sc.name)
    if s0 is None:
        return {}
    out: dict[str, Any] = {"seed_scores": s0.as_dict()}
    why = task_difference(sc)
    out["contest_task"] = why is None
    if why is not None:
        out[SEED_NOTE_KEY] = (
            f"not the contest task {sc.name} ({why}): not comparable with the seed team's figures"
        )
    return out


SCENARIO_FILE = "scenario.toml"
"""The scenario a flight flew, in its folder (read back by ``--from``)."""


@dataclass(frozen=True, slots=True)
class _Flown:
    """One flight folder written: its metrics (non-finite floats kept) and why it stopped."""

    metrics: dict[str, Any]
    scores: ContestScores | None
    stopped: str | None


def run(args: argparse.Namespace) -> int:
    """Fly (one seed or ``--seeds N``), score and write the flight folder."""
    from dataclasses import replace

    from estwork.config import dump_toml
    from estwork.control.scores import WINDOW_START_S, score_summary
    from estwork.errors import ConfigError, DataWarning, EstworkError
    from estwork.filters import make_filter, names
    from estwork.filters.tuning import GateTuning
    from estwork.oosm import Gate, make_strategy, pick_options
    from estwork.oosm.registry import STRATEGIES
    from estwork.outputs import atomic_dir, check_output
    from estwork.report.flight_text import limits_text

    paths = (args.scenario, args.config, args.gains, args.from_log)
    inputs = [Path(p) for p in paths if p and Path(p).exists()]
    kind = FLIGHT_KIND if args.seeds is None else FLIGHTS_KIND
    check_output(args.out, inputs=inputs, force=args.force, kind=kind)
    defaults = {"--filter": DEFAULT_FILTER, "--oosm": DEFAULT_STRATEGY, "--config": None}  # the parser's
    chosen = {"--filter": args.filter, "--oosm": args.oosm, "--config": args.config}
    unused = [o for o, d in defaults.items() if chosen[o] != d]
    if args.on_truth and unused:
        msg = f"--on-truth flies the position loop on the true state: {', '.join(unused)} not used"
        warnings.warn(msg, DataWarning, stacklevel=1)
    if not args.on_truth:
        if args.filter not in names():
            make_filter(args.filter)  # raises with the valid names
        if args.oosm not in STRATEGIES:
            pick_options(args.oosm, {})  # raises with the valid names
        # a strategy refuses a filter it cannot drive (larsen on a UKF) before anything runs
        make_strategy(args.oosm, make_filter(args.filter), Gate(GateTuning()))
    sc = flight_scenario(args)
    if sc.duration_s < WINDOW_START_S:
        msg = (
            f"a {sc.duration_s:g} s flight ends before its scores' window starts at {WINDOW_START_S:g} s; "
            f"fly at least that long (--duration {WINDOW_START_S:g} or more)"
        )
        raise ConfigError(msg)
    gains_name = args.gains or default_gains(sc.name, None if args.on_truth else f"{args.filter}_{args.oosm}")
    flight_gains(sc, gains_name)  # a bad gain file or tuning fails here, before anything is flown
    if not args.on_truth:
        flight_tuning(sc, args.filter, args.config)
    mode = "truth" if args.on_truth else f"{args.filter}/{args.oosm}"
    if args.seeds is None:
        flown = _fly_folder(args, sc, gains_name, args.out)
        if flown.stopped is not None:
            msg = f"flight {sc.name} on {mode} diverged {flown.stopped}; what was flown is in {args.out}"
            raise EstworkError(msg)
        line = _score_line(flown.metrics, flown.metrics.get("seed_scores"), flown.metrics.get(SEED_NOTE_KEY))
        limits = limits_text(flown.metrics)
        print(f"{args.out}: {sc.name} on {mode}: {line}" + (f"; {limits}" if limits else ""))
        return 0
    if sc.seed + args.seeds - 1 > MAX_SEED:
        msg = (
            f"--seeds {args.seeds} from seed {sc.seed} passes the largest seed 2**63 - 1; "
            "start from a lower --seed"
        )
        raise ConfigError(msg)
    seeds = [sc.seed + i for i in range(args.seeds)]
    partial = _partial_dir(args.out, fresh=args.force)
    flights = {
        s: _fly_folder(args, replace(sc, seed=s), gains_name, partial / f"seed-{s}", resumable=True)
        for s in seeds
    }
    summary = score_summary([f.scores for f in flights.values()])
    diverged = {str(s): f.stopped for s, f in flights.items() if f.stopped is not None}
    metrics: dict[str, Any] = {
        "scenario": sc.name,
        "mode": mode,
        "seeds": seeds,
        "scores": summary,
        **{f"{k}_{stat}": v[stat] for k, v in summary.items() for stat in ("mean", "worst")},
        "per_seed": {str(s): _scores_dict(f.scores) for s, f in flights.items()},
    }
    unsettled = {
        str(s): f.scores.final_position_error_m
        for s, f in flights.items()
        if f.scores is not None and f.scores.settled is False
    }
    if unsettled:  # settling_time_s_mean and _worst are null (inf): these seeds never settled
        metrics["unsettled"] = unsettled
    first = next(iter(flights.values())).metrics
    for key in ("seed_scores", "contest_task", SEED_NOTE_KEY):
        if key in first:
            metrics[key] = first[key]
    if diverged:
        metrics["diverged"] = diverged
    with atomic_dir(args.out, FLIGHTS_KIND, marker={"scenario": sc.name, "seeds": seeds}) as tmp:
        _write_json(tmp / "metrics.json", metrics)
        (tmp / "config.toml").write_text(
            dump_toml({"command": _command(args), "scenario": sc.name, "mode": mode, "seeds": seeds}),
            encoding="utf-8",
        )
        _link_seeds(partial, tmp, seeds)  # hard links: OUT.partial stays whole until OUT is in place
    shutil.rmtree(partial, ignore_errors=True)
    s0 = metrics.get("seed_scores")
    for stat in ("mean", "worst"):
        shown: dict[str, Any] = {k: v[stat] for k, v in summary.items()}
        if unsettled:
            errors = [e for e in unsettled.values() if e is not None]
            shown |= {"settled": False, "final_position_error_m": max(errors) if errors else None}
        text = _score_line(shown, s0, metrics.get(SEED_NOTE_KEY))
        print(f"{args.out}: {sc.name} on {mode}, {len(seeds)} seeds, {stat}: {text}")
    if diverged:
        s, why = next(iter(diverged.items()))
        msg = (
            f"{len(diverged)} of {len(seeds)} flights of {sc.name} on {mode} diverged "
            f"(first: seed {s} {why}); what was flown is in {args.out}"
        )
        raise EstworkError(msg)
    return 0


PARTIAL_SUFFIX = ".partial"
"""``RUN.partial``, beside ``RUN``: the seeds ``fly --seeds`` has finished so far (:func:`_partial_dir`)."""

PARTIAL_KIND = "flights-partial"
"""Marker kind of ``RUN.partial`` (never complete: it is not an output)."""


_OWN_PARTIAL_ENTRY = re.compile(r"\.estwork\.json|seed-\d+(\.json)?|\.seed-\d+(\.json)?\.tmp-\w+")
"""What ``RUN.partial`` holds of fly's own: its marker, seed folders and records, their temporaries."""


def _partial_dir(out: Path, *, fresh: bool = False) -> Path:
    """The folder of finished seeds of ``fly --seeds N -o out``, created when missing.

    ``fresh`` (``--force``): an existing one of estwork's is emptied first (every seed flown again).

    Each seed is flown into ``out.partial/seed-<s>/`` (written atomically) and recorded in
    ``seed-<s>.json`` with the digest of everything its folder records (command line, scenario,
    gains, tuning, estwork's version and source).  Ctrl-C keeps them; the same command run again
    reuses each seed whose digest matches and flies the others.  When all seeds are flown they are
    linked into ``out``, and ``out.partial`` is removed once ``out`` is in place.

    Raises:
        OutputError: ``out.partial`` exists and is not such a folder.
    """
    from estwork.errors import OutputError
    from estwork.outputs import MARKER, read_marker

    path = Path(os.path.abspath(out)).with_name(Path(os.path.abspath(out)).name + PARTIAL_SUFFIX)
    if path.exists() or path.is_symlink():
        marker = read_marker(path) if path.is_dir() and not path.is_symlink() else None
        if marker is None or marker.get("kind") != PARTIAL_KIND:
            msg = (
                f"{str(path)!r} is in the way: fly --seeds keeps its finished seeds there, and it is not "
                "estwork's; remove it or choose another -o"
            )
            raise OutputError(msg)
        foreign = sorted(e.name for e in path.iterdir() if not _OWN_PARTIAL_ENTRY.fullmatch(e.name))
        if foreign:  # removed with the folder once the flights are in place: never a user's file
            msg = (
                f"{str(path)!r} (where fly --seeds keeps its finished seeds) holds {foreign[0]!r}, which "
                "fly did not write; move it away or choose another -o"
            )
            raise OutputError(msg)
        if not fresh:
            return path
        shutil.rmtree(path)
    path.mkdir(parents=True)
    marker_doc = {"kind": PARTIAL_KIND, "complete": False, "of": str(out)}
    (path / MARKER).write_text(json.dumps(marker_doc, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    return path


def _link_seeds(partial: Path, tmp: Path, seeds: list[int]) -> None:
    """Hard-link the seed folders of ``partial`` into ``tmp`` (a copy where links fail).

    ``partial`` keeps its files, so an interrupt before ``tmp`` becomes the output loses
    no finished seed; the caller removes ``partial`` once the output is in place.
    """

    def link(src: str, dst: str) -> None:
        try:
            os.link(src, dst)
        except OSError:
            shutil.copy2(src, dst)

    for s in seeds:
        shutil.copytree(partial / f"seed-{s}", tmp / f"seed-{s}", copy_function=link)


@functools.cache
def _code_digest() -> str:
    """SHA-256 of estwork's own source files: a finished seed is reused only by the code that flew it."""
    import estwork

    root = Path(estwork.__file__).parent
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _reused(record: Path, key: str, out: Path) -> _Flown | None:
    """The seed flown earlier into ``out`` when ``record`` says so for the digest ``key``, else None."""
    from estwork.control.scores import ContestScores
    from estwork.outputs import is_complete

    try:
        doc = json.loads(record.read_text(encoding="utf-8"))
        if doc.get("key") != key or not is_complete(out, FLIGHT_KIND):
            return None
        metrics = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
        scores = None if doc["scores"] is None else ContestScores.from_dict(doc["scores"])
        return _Flown(metrics, scores, doc["stopped"])
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None


def _command(args: argparse.Namespace) -> str:
    from estwork.cli import command_line

    return command_line(args)


def _write_json(path: Path, doc: dict[str, Any]) -> None:
    path.write_text(
        json.dumps(_strict_json(doc), indent=1, sort_keys=True, default=_json_default, allow_nan=False)
        + "\n",
        encoding="utf-8",
    )


def _fly_folder(
    args: argparse.Namespace,
    sc: ScenarioParams,
    gains_name: str | None,
    out: Path,
    *,
    resumable: bool = False,
) -> _Flown:
    """Fly ``sc`` and write its flight folder at ``out`` (kept, with the cause, when it diverges).

    ``resumable``: record the flight in ``out.json`` beside it, and reuse the folder instead of
    flying when that record names the same inputs (``fly --seeds``, see :func:`_partial_dir`).
    """
    from estwork.cli import progress_enabled
    from estwork.config import dump_toml, to_mapping
    from estwork.eval import metrics, with_nees
    from estwork.eval.metrics import truth_at_estimates
    from estwork.filters import make_filter
    from estwork.io import save
    from estwork.io.progress import progress_bar
    from estwork.oosm import pick_options
    from estwork.oosm.registry import STRATEGIES
    from estwork.outputs import atomic_dir
    from estwork.replay.engine import warn_unused
    from estwork.replay.estimates import Estimates
    from estwork.replay.live import LiveEstimator
    from estwork.replay.recorders import CompensatedRecorder, InnovationRecorder, OnlineRecorder
    from estwork.replay.stats import ReplayStats
    from estwork.report.flight_page import write_flight_report
    from estwork.report.flight_text import limits_text
    from estwork.sim.closed_loop import fly

    gains = flight_gains(sc, gains_name)
    n_imu = round(sc.duration_s * sc.imu.rate_hz)
    dt_ns = round(1e9 / sc.imu.rate_hz)
    config: dict[str, Any] = {
        "command": _command(args),
        "scenario": sc.name,
        "seed": sc.seed,
        "duration_s": sc.duration_s,
        "on_truth": bool(args.on_truth),
        "gains_file": gains_name or "(scenario controller)",
        "gains": to_mapping(gains),
    }
    if not args.on_truth:
        shipped = default_flight_tuning(sc.name, args.filter)
        config["tuning_file"] = str(args.config) if args.config else shipped
    if args.from_log is not None:
        config["from"] = str(args.from_log)
    live: LiveEstimator | None = None
    tuning = None
    if not args.on_truth:
        tuning = flight_tuning(sc, args.filter, args.config)
        options = pick_options(args.oosm, {"horizon_s": 2.0, "tolerance_s": 0.02})  # replay's defaults
        filt = make_filter(args.filter, tuning)
        imu_t_ns = sc.start_time_ns + np.arange(1, n_imu + 1, dtype=np.int64) * dt_ns
        online = OnlineRecorder(filt, imu_t_ns, keep_pv_cov=True)
        innovations = InnovationRecorder(round(sc.duration_s * sc.pose.rate_hz) + 1)
        compensated = CompensatedRecorder(filt, keep_pv_cov=True)
        live = LiveEstimator(
            filt,
            args.oosm,
            np.array(tuning.initial.x0, dtype=np.float64) if tuning.initial.x0 else filt.estimate().x,
            np.diag(tuning.initial.p0_var) if tuning.initial.p0_var else filt.estimate().P,
            gate=tuning.gate,
            strategy_options=to_mapping(options),
            recorders=(online, innovations, compensated),
            stamp_jitter_s=tuning.measurement.stamp_jitter_s,
        )
        config |= {"filter": args.filter, "oosm": args.oosm, "tuning": to_mapping(tuning)}
    record = out.with_name(out.name + ".json")
    key = ""
    if resumable:
        from estwork import __version__

        recorded = {
            "estwork": __version__,
            "code": _code_digest(),
            "config": config,
            "scenario": to_mapping(sc),
        }
        key = hashlib.sha256(json.dumps(recorded, sort_keys=True, default=str).encode()).hexdigest()
        done = _reused(record, key, out)
        if done is not None:
            return done
        record.unlink(missing_ok=True)  # the folder is flown again: no record may vouch for it meanwhile
    max_w = sc.vehicle.max_rotor_speed_radps
    tick, close = progress_bar(n_imu, progress_enabled(args), f"fly {sc.name} seed {sc.seed}", unit="step")
    try:
        result = fly(sc, gains, estimator=live, tick=tick, stop=divergence_check(max_w, 1.0 / sc.imu.rate_hz))
    finally:
        close()
    flight, log = result.sim.flight, result.sim.log
    result_metrics: dict[str, Any] = {"scenario": sc.name, **_scores_dict(result.scores)}
    result_metrics |= _seed_comparison(sc) | result.limits.as_dict()
    limits = limits_text(result_metrics)
    stopped = result.stopped if result.stopped is None or limits is None else f"{result.stopped} ({limits})"
    if stopped is not None:
        result_metrics["diverged"] = stopped
    est: Estimates | None = None
    truth = None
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
        ).with_after_end(live.delivered)
        produces = STRATEGIES[args.oosm].produces_compensated
        est = Estimates(
            online.frame(),
            innovations.frame(),
            stats,
            live.filt.name,
            args.oosm,
            compensated.frame() if produces else None,
            online.pv_cov(),
            filtered_pv_cov=compensated.pv_cov() if produces else None,
        )
        truth = (
            log.truth if log.truth is not None and len(log.truth) >= 2 else None
        )  # a flight stopped at once
        est = with_nees(est, truth)
        if stopped is None:  # a flight cut short says so already
            warn_unused(log, est)
        result_metrics |= {"estimation": metrics(est, truth)}
    with atomic_dir(
        out,
        FLIGHT_KIND,
        marker={"scenario": sc.name, **({"diverged": stopped} if stopped else {})},
    ) as tmp:
        flight.to_parquet(tmp / "flight.parquet")
        save(log, tmp / "log", format="parquet")
        (tmp / "config.toml").write_text(dump_toml(config), encoding="utf-8")
        (tmp / SCENARIO_FILE).write_text(dump_toml(to_mapping(sc)), encoding="utf-8")
        _write_json(tmp / "metrics.json", result_metrics)
        if tuning is not None:
            (tmp / "tuning.toml").write_text(dump_toml(to_mapping(tuning)), encoding="utf-8")
        if est is not None:
            est.states.to_parquet(tmp / "estimates.parquet")
            est.innovations.to_parquet(tmp / "innovations.parquet")
            if est.filtered is not None:
                est.filtered.to_parquet(tmp / "estimates_filtered.parquet")
            if truth is not None:
                truth_at_estimates(truth, est.states.index).to_parquet(tmp / "truth_at_estimates.parquet")
        write_flight_report(tmp)
    if resumable:
        from estwork.outputs import write_atomic_text

        scores = None if result.scores is None else _scores_dict(result.scores)
        doc = {"key": key, "scores": scores, "stopped": stopped}
        write_atomic_text(record, json.dumps(doc, sort_keys=True) + "\n")  # inf kept (never settles)
    return _Flown(result_metrics, result.scores, stopped)


def _fmt(v: float | None, unit: str) -> str:
    digits = 2 if unit == "s" else 4
    return "—" if v is None or not math.isfinite(v) else f"{v:.{digits}f} {unit}"


def _settling(m: dict[str, Any]) -> str:
    """The settling time, ``never (… m off at the end …)`` when it was never reached, ``—`` in still air."""
    from estwork.report.flight_text import never_settled_text

    if m.get("settled") is False:
        return never_settled_text(m.get("final_position_error_m"))
    return _fmt(m.get("settling_time_s"), "s")


def _score_line(m: dict[str, Any], s0: dict[str, Any] | None, note: str | None = None) -> str:
    """``position RMS … (seed …), ω RMS … (seed …), settling … (seed …)``, and ``note`` (why the
    seed team's figures do not compare) after a ``;``."""
    parts = []
    for key, name, unit in (
        ("position_rms_m", "position RMS", "m"),
        ("angular_velocity_rms_radps", "ω RMS", "rad/s"),
        ("settling_time_s", "settling", "s"),
    ):
        seed_v = None if s0 is None else s0.get(key)
        value = _settling(m) if key == "settling_time_s" else _fmt(m.get(key), unit)
        parts.append(f"{name} {value} (seed {_fmt(seed_v, unit)})")
    return ", ".join(parts) + (f"; {note}" if note else "")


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
