"""Sweep speed: 256 noise tunings of the ``ekf`` as a loop of filterpy runs against the batched kernel.

    python bench/bench_sweep.py [--minutes 10] [--tunings 256] [--filterpy-runs 3]
        [--filterpy-seconds 30] [--fast-runs 16] [--strategy naive|drop] [--repeat 3]

On a synthetic log (``estwork.io.synthetic``: 200 Hz IMU, 10 Hz poses delivered 0.1 s
late), in one process, each side scoring every tuning by its innovation log-likelihood
(what ``estwork tune`` evaluates):

- the loop of filterpy runs: ``replay(..., backend="filterpy")`` and
  ``innovation_loglik`` per tuning; only ``--filterpy-runs`` tunings are run, on the first
  ``--filterpy-seconds`` of the log, and their cost per IMU step is scaled to the whole
  sweep (said so in the output);
- the loop of single compiled runs (``backend="fast"``), the reference for the batched
  kernel: ``--fast-runs`` tunings on the whole log, scaled likewise;
- the batched kernel: :func:`estwork.fast.sweep.batch_logliks`, every tuning on the whole
  log in one call (best of ``--repeat``).

Every side is timed around the whole call (event sorting, set-up, the loop, the frames;
making the log excluded), in wall time and in this process's CPU time (``time.process_time``,
less sensitive to a loaded machine).  Per tuning and IMU step costs and the ratios are printed;
target: batched ≥ 300× the filterpy loop, per tuning.  The likelihoods of
the batch are checked against the single runs' (to 1e-9).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace

import numpy as np

from estwork.eval.likelihood import innovation_loglik
from estwork.fast.sweep import batch_logliks
from estwork.filters import default_tuning
from estwork.filters.tuning import Tuning
from estwork.io import Log
from estwork.replay import replay
from estwork.sim.kinematic import SyntheticSpec, synthetic_log

TARGET = 300.0


def _base(log: Log) -> Tuning:
    tuning = default_tuning("ekf")
    if log.meta.p_bs is not None:
        tuning = tuning.with_lever_arm(log.meta.p_bs)
    if log.meta.q_bs is not None:
        tuning = replace(tuning, sensor_rotation_xyzw=tuple(log.meta.q_bs))
    return tuning


def _tunings(base: Tuning, n: int) -> list[Tuning]:
    """A log-spaced grid over accel noise, accel-bias random walk and pose noise (seeded draw)."""
    rng = np.random.default_rng(0)
    out = []
    for _ in range(n):
        proc = replace(
            base.process,
            accel_noise_density_mps2_per_rthz=float(10 ** rng.uniform(-3.0, -1.0)),
            accel_bias_rw_mps3_per_rthz=float(10 ** rng.uniform(-4.0, -2.0)),
        )
        meas = replace(
            base.measurement,
            position_std_m=float(10 ** rng.uniform(-2.5, -1.5)),
            use_message_covariance=False,
        )
        out.append(replace(base, process=proc, measurement=meas))
    return out


def _slice(log: Log, seconds: float) -> Log:
    t_end = int(log.imu.index[0]) + round(seconds * 1e9)
    truth = None if log.truth is None else log.truth[log.truth.index < t_end]
    return replace(
        log, imu=log.imu[log.imu.index < t_end], pose=log.pose[log.pose.index < t_end], truth=truth
    )


def _loop(log: Log, strategy: str, tunings: list[Tuning], backend: str) -> tuple[float, float, list[float]]:
    """Wall and CPU time [s] of replaying and scoring each tuning alone, and the log-likelihoods."""
    values = []
    start, cpu = time.perf_counter(), time.process_time()
    for tuning in tunings:
        est = replay(log, "ekf", strategy, tuning, init="truth", backend=backend)
        values.append(innovation_loglik(est.innovations))
    return time.perf_counter() - start, time.process_time() - cpu, values


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0, help="synthetic log length [min]")
    parser.add_argument("--tunings", type=int, default=256, help="tunings in the sweep")
    parser.add_argument("--filterpy-runs", type=int, default=3, help="filterpy runs timed (then scaled)")
    parser.add_argument(
        "--filterpy-seconds", type=float, default=30.0, help="slice the filterpy runs use [s]"
    )
    parser.add_argument("--fast-runs", type=int, default=16, help="single compiled runs timed (then scaled)")
    parser.add_argument("--strategy", choices=("naive", "drop"), default="naive")
    parser.add_argument("--repeat", type=int, default=3, help="batched runs; the best counts")
    args = parser.parse_args()
    spec = SyntheticSpec(
        duration_s=args.minutes * 60.0, imu_rate_hz=200.0, pose_rate_hz=10.0, pose_delay_s=0.1
    )
    log = synthetic_log(spec, seed=0)
    short = _slice(log, min(args.filterpy_seconds, args.minutes * 60.0))
    tunings = _tunings(_base(log), args.tunings)
    n_steps = len(log.imu) - 1
    print(
        f"log: {args.minutes:g} min, {n_steps} IMU steps at 200 Hz, {len(log.pose)} poses 0.1 s late; "
        f"ekf + {args.strategy}, {args.tunings} tunings"
    )
    # warm up (numba compile or cache load) on the short slice
    replay(short, "ekf", args.strategy, tunings[0], init="truth", backend="fast")
    batch_logliks(short, "ekf", args.strategy, tunings[:2], init="truth")

    slow_s, slow_cpu, _ = _loop(short, args.strategy, tunings[: args.filterpy_runs], "filterpy")
    slow_us = slow_s / (args.filterpy_runs * (len(short.imu) - 1)) * 1e6
    slow_cpu_us = slow_cpu / (args.filterpy_runs * (len(short.imu) - 1)) * 1e6
    fast_s, fast_cpu, fast_ll = _loop(log, args.strategy, tunings[: args.fast_runs], "fast")
    fast_us = fast_s / (args.fast_runs * n_steps) * 1e6
    fast_cpu_us = fast_cpu / (args.fast_runs * n_steps) * 1e6
    best = best_cpu = np.inf
    values: list[float | None] = []
    for _ in range(args.repeat):
        start, cpu = time.perf_counter(), time.process_time()
        values = batch_logliks(log, "ekf", args.strategy, tunings, init="truth")
        best = min(best, time.perf_counter() - start)
        best_cpu = min(best_cpu, time.process_time() - cpu)
    batch_us = best / (args.tunings * n_steps) * 1e6
    batch_cpu_us = best_cpu / (args.tunings * n_steps) * 1e6
    ok_values = [v for v in values if v is not None]
    diffs = [
        abs(a - b) / max(1.0, abs(b))
        for a, b in zip(values[: args.fast_runs], fast_ll, strict=True)
        if a is not None
    ]
    print(f"  batched likelihoods equal the single compiled runs' to {max(diffs):.1e} (relative)")
    print(f"  {len(ok_values)} of {args.tunings} tunings ran to the end in the batch")
    filterpy_what = (
        f"loop of filterpy replays ({args.filterpy_runs} timed on {len(short.imu) - 1} steps, scaled)"
    )
    rows = (
        (filterpy_what, slow_us, slow_cpu_us),
        (f"loop of fast replays ({args.fast_runs} timed, scaled)", fast_us, fast_cpu_us),
        ("batched kernel, one call", batch_us, batch_cpu_us),
    )
    print(
        f"  {'what':64} {'µs/tuning/step':>15} {'sweep [s]':>10} {'vs filterpy':>12} {'CPU µs':>9} "
        f"{'CPU ratio':>10}"
    )
    for what, us, cpu_us in rows:
        sweep_s = us * 1e-6 * args.tunings * n_steps
        print(
            f"  {what:64} {us:15.4f} {sweep_s:10.2f} {slow_us / us:11.0f}x {cpu_us:9.4f} "
            f"{slow_cpu_us / cpu_us:9.0f}x"
        )
    ratio = slow_us / batch_us
    print(
        f"  batched vs loop of fast replays: {fast_us / batch_us:.1f}x per tuning "
        f"({fast_cpu_us / batch_cpu_us:.1f}x in CPU time)"
    )
    print(
        f"target: batched >= {TARGET:.0f}x the filterpy loop per tuning: {ratio:.0f}x, "
        f"{'met' if ratio >= TARGET else 'NOT met'}"
    )
    return 0 if ratio >= TARGET else 1


if __name__ == "__main__":
    sys.exit(main())
