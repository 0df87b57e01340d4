"""The contest scores of the three tasks, on truth and with the estimator in the loop.

Each flight is :func:`estwork.sim.closed_loop.fly` with the task's shipped gain file
(``estwork/control/gains/<task>.toml``, or ``--gains``): the attitude loop on the IMU, the
position loop on the true state (``truth``) or on a filter behind a delay strategy
(``ekf/reprocess`` …) fed online with the 100 Hz IMU and the 10 Hz pose delivered 0.1 s late.
The filter uses the shipped C3-simulator tuning with the mount's lever arm and starts from the
hover point, zero velocity and the IMU's nominal accelerometer offset (the seed's ``x0`` bias).

    python bench/fly_scores.py --tasks t3_1_hover t3_2_wind t3_3_gust --modes truth ekf/reprocess \\
        -o bench/results/fly_scores.md
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from importlib.resources import files
from pathlib import Path

import numpy as np

from estwork.control.gain_files import load_gains
from estwork.control.scores import SEED_SCORES
from estwork.filters.registry import make_filter
from estwork.filters.tuning import InitialTuning, load_tuning
from estwork.replay.live import LiveEstimator
from estwork.sim import ScenarioParams, load_scenario
from estwork.sim.closed_loop import fly


def estimator_for(
    sc: ScenarioParams, filter_name: str, strategy: str, *, process: dict[str, float] | None = None
) -> LiveEstimator:
    """``filter_name`` behind ``strategy`` with the C3 tuning, started at the scenario's hover.

    ``process`` overrides keys of the tuning's ``[process]`` table.
    """
    tuning = load_tuning(str(files("estwork") / "filters" / "tunings" / "euroc_c3_sim.toml"))
    tuning = replace(tuning, process=replace(tuning.process, **(process or {})))
    x0 = (*sc.initial_position_m, 0.0, 0.0, 0.0, *sc.imu.accel_offset_mps2)
    p0 = (1e-4,) * 6 + (1e-2,) * 3
    tuning = replace(tuning.with_lever_arm(sc.pose.p_bs_m), initial=InitialTuning(x0=x0, p0_var=p0))
    filt = make_filter(filter_name, tuning)
    return LiveEstimator(filt, strategy, np.array(x0), np.diag(p0))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tasks", nargs="+", default=sorted(SEED_SCORES))
    ap.add_argument("--modes", nargs="+", default=["truth", "ekf/reprocess"], help="truth or FILTER/STRATEGY")
    ap.add_argument("--gains", help="one gain file for every task (default: the task's shipped file)")
    ap.add_argument("--seeds", type=int, nargs="*", help="noise seeds (default: the scenario's)")
    ap.add_argument("--accel-density", type=float, help="filter accel_noise_density_mps2_per_rthz")
    ap.add_argument("--accel-bias-rw", type=float, help="filter accel_bias_rw_mps3_per_rthz")
    ap.add_argument("-o", "--out", type=Path, help="append the table here (Markdown)")
    args = ap.parse_args()
    process = {
        k: v
        for k, v in (
            ("accel_noise_density_mps2_per_rthz", args.accel_density),
            ("accel_bias_rw_mps3_per_rthz", args.accel_bias_rw),
        )
        if v is not None
    }

    def label(mode: str) -> str:
        return mode if mode == "truth" or not process else f"{mode} {process}"

    rows = [
        "| task | position loop on | seed | gains | position RMS [m] | ω RMS [rad/s] | settling [s] "
        "| wall [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for task in args.tasks:
        base = load_scenario(task)
        gains_name = args.gains or task
        gains = load_gains(gains_name)
        s0 = SEED_SCORES[task]
        st0 = "—" if s0.settling_time_s is None else f"{s0.settling_time_s:.2f}"
        w0 = s0.angular_velocity_rms_radps
        rows.append(f"| {task} | (seed team) | | | {s0.position_rms_m:.3f} | {w0:.3f} | {st0} | |")
        for seed in args.seeds or [base.seed]:
            sc = replace(base, seed=seed)
            for mode in args.modes:
                est = None if mode == "truth" else estimator_for(sc, *mode.split("/"), process=process)
                t0 = time.perf_counter()
                s = fly(sc, gains, estimator=est).scores
                st = "—" if s.settling_time_s is None else f"{s.settling_time_s:.2f}"
                rows.append(
                    f"| {task} | {label(mode)} | {seed} | {Path(gains_name).stem} | {s.position_rms_m:.4f} | "
                    f"{s.angular_velocity_rms_radps:.4f} | {st} | {time.perf_counter() - t0:.0f} |"
                )
                print(rows[-1], flush=True)
    table = "\n".join(rows) + "\n"
    if args.out is not None:
        with args.out.open("a") as fh:
            fh.write(table + "\n")
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
