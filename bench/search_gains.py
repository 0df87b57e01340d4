"""Search controller gains per contest task on the closed loop flown on truth.

The flight is :func:`estwork.sim.closed_loop.fly` with the position loop on the true
position/velocity and the attitude loop on the IMU (AHRS orientation + gyro through the
``[imu_attitude]`` prefilter), the contest scores of DESIGN §7, and the cost

    J = max_i r_i + 100 · Σ_{i ∈ {position, settling}} max(0, r_i − 0.9),   r_i = score_i / seed_i

(the largest ratio to the seed team's figure, plus a penalty that keeps position RMS and
settling time 10 % inside the seed's even when the angular-velocity figure cannot be reached,
as in task 3.3, where the minimax alone would trade position for rate).

Search: the parameters are the x/y backstepping gains ``c, c_dot, λ`` (``c_x = c_y`` …) and the
roll/pitch attitude gains ``K_R, K_ω``.  (1) ``--samples`` gain sets drawn log-uniformly from
the box ``LOW … HIGH`` are scored on the linearised hover model of ``bench/hover_surrogate.py``
(seconds for thousands); (2) its ``--top`` best by ``J`` are flown on the full simulator;
(3) Nelder–Mead in log space from the best flown set, ``--refine`` full flights.  The fixed
settings (altitude and yaw gains, the IMU prefilter) come from ``--start`` (a gain file), which
is flown first.  Every evaluation is a row of the results table (``-o``, Markdown);
the best gain set is written as a gain file (``--write``).

    python bench/search_gains.py t3_2_wind --start seed -o bench/results/search_t3_2_wind.md \\
        --write estwork/control/gains/t3_2_wind.toml
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from estwork.control.gain_files import ControlGains, load_gains
from estwork.control.scores import SEED_SCORES, ContestScores
from estwork.sim import load_scenario
from estwork.sim.closed_loop import fly

sys.path.insert(0, str(Path(__file__).parent))
from fly_scores import estimator_for
from hover_surrogate import surrogate_scores

NAMES = ("c_xy", "c_xydot", "lambda_xy", "K_R", "K_w")
LOW = np.array([0.2, 0.2, 0.05, 0.5, 0.1])
HIGH = np.array([10.0, 10.0, 10.0, 12.0, 1.2])


def params_of(g: ControlGains) -> np.ndarray:
    """The searched parameters of a gain set, shape (5,)."""
    c = g.controller
    return np.array([c.c_x, c.c_xdot, c.lambda_x, c.attitude_gain[0], c.angular_rate_gain[0]])


def gains_of(base: ControlGains, x: np.ndarray) -> ControlGains:
    """``base`` with the searched parameters set from ``x`` (shape (5,))."""
    c, cd, lam, kr, kw = (float(v) for v in x)
    ctrl = replace(
        base.controller,
        c_x=c,
        c_y=c,
        c_xdot=cd,
        c_ydot=cd,
        lambda_x=lam,
        lambda_y=lam,
        attitude_gain=(kr, kr, base.controller.attitude_gain[2]),
        angular_rate_gain=(kw, kw, base.controller.angular_rate_gain[2]),
    )
    return replace(base, controller=ctrl)


def cost(task: str, s: ContestScores) -> float:
    """``J`` of the module docstring (capped at 1000 for flights that never settle)."""
    seed = SEED_SCORES[task]
    r = {
        "pos": s.position_rms_m / seed.position_rms_m,
        "w": s.angular_velocity_rms_radps / seed.angular_velocity_rms_radps,
    }
    if seed.settling_time_s is not None and s.settling_time_s is not None:
        r["settle"] = s.settling_time_s / seed.settling_time_s
    j = max(r.values()) + 100.0 * sum(max(0.0, r[k] - 0.9) for k in ("pos", "settle") if k in r)
    return float(min(j, 1000.0)) if math.isfinite(j) else 1000.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("task", choices=sorted(SEED_SCORES))
    ap.add_argument("--start", default="seed", help="gain file or shipped name to start from")
    ap.add_argument("--samples", type=int, default=3000, help="gain sets scored on the surrogate")
    ap.add_argument("--top", type=int, default=4, help="best surrogate sets flown on the simulator")
    ap.add_argument("--refine", type=int, default=30, help="Nelder–Mead evaluations")
    ap.add_argument("--seed", type=int, default=0, help="sampling seed")
    ap.add_argument(
        "--estimator", help="fly the position loop on FILTER/STRATEGY (e.g. ekf/reprocess) instead of truth"
    )
    ap.add_argument("--x0", help="comma-separated start point (default: the start file's gains)")
    ap.add_argument("-o", "--out", type=Path, required=True, help="results table (Markdown)")
    ap.add_argument("--write", type=Path, help="write the best gain set here (TOML)")
    args = ap.parse_args()

    sc = load_scenario(args.task)
    base = load_gains(args.start)
    x0 = np.log(params_of(base) if args.x0 is None else np.array([float(v) for v in args.x0.split(",")]))
    rows: list[str] = []
    best: list[tuple[float, np.ndarray, ContestScores]] = []

    def evaluate(logx: np.ndarray, phase: str) -> float:
        x = np.exp(logx)
        t0 = time.perf_counter()
        try:
            est = None if args.estimator is None else estimator_for(sc, *args.estimator.split("/"))
            s = fly(sc, gains_of(base, x), estimator=est).scores
        except (ValueError, FloatingPointError) as err:  # a gain set that crashes the flight
            print(f"{phase}: {x} failed: {err}", file=sys.stderr)
            return 1000.0
        j = cost(args.task, s)
        settle = "—" if s.settling_time_s is None else f"{s.settling_time_s:.2f}"
        rows.append(
            f"| {len(rows) + 1} | {phase} | "
            + " | ".join(f"{v:.4g}" for v in x)
            + f" | {s.position_rms_m:.4f} | {s.angular_velocity_rms_radps:.4f} | {settle} | {j:.3f} |"
        )
        best.append((j, x, s))
        print(rows[-1], f"({time.perf_counter() - t0:.1f} s)", flush=True)
        write_table()
        return j

    def write_table() -> None:
        head = (
            f"# Gain search for {args.task} (bench/search_gains.py, start {args.start!r})\n\n"
            f"Seed figures: {SEED_SCORES[args.task].as_dict()}.\n"
            f"Position loop on {args.estimator or 'truth'}, attitude loop on the IMU.\n\n"
            "| # | phase | "
            + " | ".join(NAMES)
            + " | position RMS [m] | ω RMS [rad/s] | settling [s] | J |\n"
            "|" + "---|" * (len(NAMES) + 6) + "\n"
        )
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(head + "\n".join(rows) + "\n")

    evaluate(x0, "start")
    rng = np.random.default_rng(args.seed)
    if args.top > 0:  # the linear model is noise-free: it ranks disturbance responses only
        cand = np.exp(rng.uniform(np.log(LOW), np.log(HIGH), (args.samples, len(x0))))
        sur = surrogate_scores(
            sc, cand, z_gains=(base.controller.c_z, base.controller.c_zdot, base.controller.lambda_z)
        )
        j_sur = [
            cost(args.task, ContestScores(float(p), float(w), float(t)))
            for p, w, t in zip(
                sur["position_rms_m"], sur["angular_velocity_rms_radps"], sur["settling_time_s"], strict=True
            )
        ]
        for i in np.argsort(j_sur)[: args.top]:
            evaluate(np.log(cand[i]), f"surrogate (J {j_sur[i]:.3f})")
    j_best, x_best, _ = min(best, key=lambda b: b[0])
    simplex = np.log(x_best) + np.vstack([np.zeros(len(x0)), 0.25 * np.eye(len(x0))])
    minimize(
        lambda lx: evaluate(lx, "refine"),
        np.log(x_best),
        method="Nelder-Mead",
        options={"maxfev": args.refine, "initial_simplex": simplex, "xatol": 0.02, "fatol": 0.005},
    )
    j_best, x_best, s_best = min(best, key=lambda b: b[0])
    print(f"best J = {j_best:.3f}: {dict(zip(NAMES, x_best.round(4), strict=True))} -> {s_best.as_dict()}")
    if args.write is not None:
        write_gains(
            args.write, gains_of(base, x_best), f"{args.task}: best of {len(rows)} flights, J = {j_best:.3f}"
        )
    return 0


def write_gains(path: Path, g: ControlGains, note: str) -> None:
    """Write a gain file (both tables, every searched key)."""
    c, f = g.controller, g.imu_attitude
    lines = [f"# {note} (bench/search_gains.py)", "[controller]"]
    for k in ("c_x", "c_xdot", "lambda_x", "c_y", "c_ydot", "lambda_y", "c_z", "c_zdot", "lambda_z"):
        lines.append(f"{k} = {getattr(c, k):.6g}")
    lines.append(f"attitude_gain = [{', '.join(f'{v:.6g}' for v in c.attitude_gain)}]")
    lines.append(f"angular_rate_gain = [{', '.join(f'{v:.6g}' for v in c.angular_rate_gain)}]")
    lines.append(f"yaw_gain = {c.yaw_gain:.6g}")
    lines += [
        "",
        "[imu_attitude]",
        f"attitude_gain_per_s = {f.attitude_gain_per_s:.6g}",
        f"bias_gain_per_s2 = {f.bias_gain_per_s2:.6g}",
        f"rate_cutoff_hz = {f.rate_cutoff_hz:.6g}",
    ]
    path.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    sys.exit(main())
