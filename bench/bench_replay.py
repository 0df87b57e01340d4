"""Replay speed: µs per IMU step of the filterpy path against the compiled kernels.

    python bench/bench_replay.py [--minutes 60] [--filterpy-seconds 10] [--repeat 3] [--compile] [--clock cpu]
        [--ukf-minutes 5] [--ukf-filterpy-seconds 5]
    python bench/bench_replay.py --lean [--seconds 34] [--rounds 5]

On a synthetic log (``estwork.io.synthetic``: 200 Hz IMU, 10 Hz poses delivered 0.1 s
late), in one process: a bare filterpy ``ExtendedKalmanFilter`` loop of the 9-state
model (the baseline), ``estwork.replay.replay(..., backend="filterpy")`` on the first
``--filterpy-seconds`` of the log, and ``replay(..., backend="fast")`` on the whole log
(each the best of ``--repeat`` runs), for ``ekf`` × {naive, drop, reprocess},
``eskf`` × {naive, reprocess}, and the sigma-point filters ``ukf`` and ``ukf-eskf`` ×
{naive, reprocess}, whose filterpy path runs on the first ``--ukf-filterpy-seconds`` and
whose kernel on the first ``--ukf-minutes`` of the log (both are far slower per step).
Both sides are timed around the whole ``replay`` call
(event sorting, filter set-up, the loop, the frames; loading the log excluded), and
the loop alone (``stats.wall_s``, always the wall clock) is printed too.  ``--clock cpu`` times
the bare loop and the whole calls by this process's CPU time.  ``--compile``
also times a cold numba compile in a fresh process with an empty cache.  Targets:
fast ≥ 100× filterpy for ekf + reprocess, ≥ 50× for eskf + reprocess, a
1-hour ekf replay under 1 s.

``--lean`` times the filterpy path alone against the bare loop: on a
``--seconds`` log (200 Hz IMU, 10 Hz poses 80 ms late), ``--rounds`` rounds
each running the bare loop and every ``replay(..., backend="filterpy")`` of ekf/eskf ×
naive/reprocess once, interleaved so that a changing machine load hits all alike; the best
round of each counts.  Prints µs per IMU step and the ratio to the bare loop (targets:
ekf + naive ≤ 2×, ekf + reprocess ≤ 4×).  ``--clock cpu`` times this process's CPU time
instead of the wall clock (the cost on one core when other processes share the machine).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from estwork.errors import DataWarning
from estwork.filters import default_tuning, make_filter
from estwork.filters.tuning import Tuning
from estwork.io import Log
from estwork.replay import Estimates, replay
from estwork.sim.kinematic import SyntheticSpec, synthetic_log

CASES = (
    ("ekf", "naive"),
    ("ekf", "drop"),
    ("ekf", "reprocess"),
    ("eskf", "naive"),
    ("eskf", "reprocess"),
    ("ukf", "naive"),
    ("ukf", "reprocess"),
    ("ukf-eskf", "naive"),
    ("ukf-eskf", "reprocess"),
)
SIGMA_POINT = ("ukf", "ukf-eskf")
"""Filters benchmarked on the shorter slices (``--ukf-filterpy-seconds``, ``--ukf-minutes``)."""
COLD = """
import time
t0 = time.perf_counter()
from estwork.sim.kinematic import SyntheticSpec, synthetic_log
from estwork.filters import default_tuning
from estwork.replay import replay
log = synthetic_log(SyntheticSpec(duration_s=2.0))
t1 = time.perf_counter()
for name in ("ekf", "eskf"):
    for strategy in ("naive", "drop", "reprocess"):
        replay(log, name, strategy, default_tuning(name), init="truth", backend="fast")
t2 = time.perf_counter()
for name in ("ukf", "ukf-eskf"):
    for strategy in ("naive", "drop", "reprocess"):
        replay(log, name, strategy, default_tuning(name), init="truth", backend="fast")
print(f"{t1 - t0:.2f} {t2 - t1:.2f} {time.perf_counter() - t2:.2f}")
"""


def _tuning(name: str, log: Log) -> Tuning:
    tuning = default_tuning(name)
    if log.meta.p_bs is not None:
        tuning = tuning.with_lever_arm(log.meta.p_bs)
    if log.meta.q_bs is not None:
        tuning = replace(tuning, sensor_rotation_xyzw=tuple(log.meta.q_bs))
    return tuning


def _slice(log: Log, seconds: float) -> Log:
    t_end = int(log.imu.index[0]) + round(seconds * 1e9)
    truth = None if log.truth is None else log.truth[log.truth.index < t_end]
    return replace(
        log, imu=log.imu[log.imu.index < t_end], pose=log.pose[log.pose.index < t_end], truth=truth
    )


def _bare_filterpy_us(log: Log, now: Callable[[], float] = time.perf_counter) -> float:
    """µs per step of a bare filterpy EKF loop: F, Q set, predict each step, update at each pose."""
    from filterpy.kalman import ExtendedKalmanFilter

    kf = ExtendedKalmanFilter(dim_x=9, dim_z=3)
    dt = 1.0 / 200.0
    F = np.eye(9)
    F[0:3, 3:6] = dt * np.eye(3)
    F[0:3, 6:9] = -0.5 * dt * dt * np.eye(3)
    F[3:6, 6:9] = -dt * np.eye(3)
    Q = np.diag([1.6e-10] * 6 + [1.6e-7] * 3)
    R = 1e-4 * np.eye(3)
    H = np.zeros((3, 9))
    H[:, 0:3] = np.eye(3)
    z = log.pose[["px", "py", "pz"]].to_numpy()
    n = len(log.imu)
    every = max(1, n // max(1, len(z)))
    start = now()
    for k in range(n):
        kf.F = F
        kf.Q = Q
        kf.predict()
        if k % every == 0 and k // every < len(z):
            kf.update(z[k // every].reshape(3, 1), HJacobian=lambda _x: H, Hx=lambda x: H @ x, R=R)
    return (now() - start) / n * 1e6


def _cold_compile() -> str:
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = subprocess.run(
            [sys.executable, "-c", COLD], env=env, capture_output=True, text=True, check=True
        )
        imports, cold, cold_ukf = out.stdout.split()
        out = subprocess.run(
            [sys.executable, "-c", COLD], env=env, capture_output=True, text=True, check=True
        )
        _, cached, cached_ukf = out.stdout.split()
    return (
        f"numba, empty cache: imports {imports} s, compile + first runs of ekf and eskf × 3 strategies "
        f"{cold} s, then of ukf and ukf-eskf × 3 strategies {cold_ukf} s; the same from the cache: "
        f"{cached} s and {cached_ukf} s"
    )


def _best(
    log: Log,
    name: str,
    strategy: str,
    tuning: Tuning,
    backend: str,
    repeat: int,
    now: Callable[[], float] = time.perf_counter,
) -> tuple[float, Estimates]:
    """Best time [s] (by ``now``) of ``repeat`` whole ``replay`` calls, and the last estimates."""
    best, est = np.inf, None
    for _ in range(repeat):  # best of: the machine's load varies, the minimum is the cost
        start = now()
        est = replay(log, make_filter(name, tuning), strategy, tuning, init="truth", backend=backend)
        best = min(best, now() - start)
    assert est is not None
    return best, est


LEAN_CASES = (("ekf", "naive"), ("ekf", "reprocess"), ("eskf", "naive"), ("eskf", "reprocess"))
LEAN_TARGETS = {("ekf", "naive"): 2.0, ("ekf", "reprocess"): 4.0}


def lean(seconds: float, rounds: int, clock: str = "wall") -> int:
    """The filterpy path against the bare filterpy loop, interleaved rounds, best of each.

    ``clock``: ``wall`` (``time.perf_counter``) or ``cpu`` (``time.process_time``, this
    process's CPU time: the cost on one core when other processes share it).
    """
    now = time.process_time if clock == "cpu" else time.perf_counter
    spec = SyntheticSpec(duration_s=seconds, imu_rate_hz=200.0, pose_rate_hz=10.0, pose_delay_s=0.08)
    log = synthetic_log(spec, seed=0)
    tunings = {name: _tuning(name, log) for name, _ in LEAN_CASES}
    best = dict.fromkeys((("bare", ""), *LEAN_CASES), np.inf)
    steps = len(log.imu) - 1
    for _ in range(rounds):
        best["bare", ""] = min(best["bare", ""], _bare_filterpy_us(log, now))
        for name, strategy in LEAN_CASES:
            start = now()
            est = replay(log, make_filter(name, tunings[name]), strategy, tunings[name], init="truth")
            us = (now() - start) / est.stats.imu_steps * 1e6
            best[name, strategy] = min(best[name, strategy], us)
    bare = best["bare", ""]
    print(
        f"log: {seconds:g} s, {steps + 1} IMU samples at 200 Hz, {len(log.pose)} poses 80 ms late; "
        f"best of {rounds} interleaved rounds; whole replay() call, loading excluded; {clock} clock"
    )
    print(f"bare filterpy ExtendedKalmanFilter loop (9 states): {bare:.2f} µs/step")
    print(f"{'filter':6} {'strategy':10} {'µs/step':>9} {'× bare':>7}  target")
    ok = True
    for case in LEAN_CASES:
        ratio = best[case] / bare
        target = LEAN_TARGETS.get(case)
        verdict = "" if target is None else f"<= {target:g}: {'met' if ratio <= target else 'NOT met'}"
        ok &= target is None or ratio <= target
        print(f"{case[0]:6} {case[1]:10} {best[case]:9.1f} {ratio:7.2f}  {verdict}")
    return 0 if ok else 1


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lean", action="store_true", help="only the filterpy path against the bare loop")
    parser.add_argument("--seconds", type=float, default=34.0, help="--lean: log length [s]")
    parser.add_argument("--rounds", type=int, default=5, help="--lean: interleaved rounds; the best counts")
    parser.add_argument("--clock", choices=("wall", "cpu"), default="wall", help="what is timed")
    parser.add_argument("--minutes", type=float, default=60.0, help="synthetic log length [min]")
    parser.add_argument(
        "--filterpy-seconds", type=float, default=30.0, help="slice the filterpy path runs [s]"
    )
    parser.add_argument(
        "--ukf-filterpy-seconds", type=float, default=5.0, help="slice the filterpy UKFs run [s]"
    )
    parser.add_argument("--ukf-minutes", type=float, default=5.0, help="slice the UKF kernels run [min]")
    parser.add_argument("--repeat", type=int, default=3, help="kernel runs; the best counts")
    parser.add_argument("--compile", action="store_true", help="also time a cold numba compile")
    args = parser.parse_args()
    if args.lean:
        return lean(args.seconds, args.rounds, args.clock)
    if args.compile:
        print(_cold_compile())
    now = time.process_time if args.clock == "cpu" else time.perf_counter
    # drop refuses every pose of this log (all 0.1 s late, past its tolerance): its row times the
    # predict-only path, and replay's "no measurement was ever applied" warning says so each run
    warnings.filterwarnings("ignore", message=r".*no measurement was ever applied", category=DataWarning)
    t0 = time.perf_counter()
    spec = SyntheticSpec(
        duration_s=args.minutes * 60.0, imu_rate_hz=200.0, pose_rate_hz=10.0, pose_delay_s=0.1
    )
    log = synthetic_log(spec, seed=0)
    short = _slice(log, min(args.filterpy_seconds, args.minutes * 60.0))
    ukf_short = _slice(log, min(args.ukf_filterpy_seconds, args.minutes * 60.0))
    ukf_log = _slice(log, min(args.ukf_minutes, args.minutes) * 60.0)
    print(
        f"log: {args.minutes:g} min, {len(log.imu)} IMU steps at 200 Hz, {len(log.pose)} poses 0.1 s late "
        f"(made in {time.perf_counter() - t0:.1f} s); filterpy path on the first {len(short.imu)} steps "
        f"(ukf, ukf-eskf: {len(ukf_short.imu)} steps, their kernels on {len(ukf_log.imu)}); "
        f"{args.clock} clock"
    )
    bare = min(_bare_filterpy_us(short, now) for _ in range(args.repeat))
    print(f"bare filterpy ExtendedKalmanFilter loop (9 states): {bare:.2f} µs/step")
    print(
        f"{'filter':8} {'strategy':10} {'filterpy µs':>12} {'fast µs':>9} {'fast/bare':>10} "
        f"{'speed-up':>9} {'fast loop µs':>12}  whole log"
    )
    worst: dict[str, float] = {}
    for name, strategy in CASES:
        tuning = _tuning(name, log)
        head, whole = (ukf_short, ukf_log) if name in SIGMA_POINT else (short, log)
        slow, ref = _best(head, name, strategy, tuning, "filterpy", args.repeat, now)
        slow_us = slow / ref.stats["imu_steps"] * 1e6
        replay(head, make_filter(name, tuning), strategy, tuning, init="truth", backend="fast")  # compile
        best, est = _best(whole, name, strategy, tuning, "fast", args.repeat, now)
        fast_us = best / est.stats.imu_steps * 1e6
        loop_us = est.stats.wall_s / est.stats.imu_steps * 1e6
        ratio = slow_us / fast_us
        worst[f"{name}+{strategy}"] = ratio
        print(
            f"{name:8} {strategy:10} {slow_us:12.1f} {fast_us:9.3f} {fast_us / bare:10.3f} {ratio:8.0f}x "
            f"{loop_us:12.3f}  {best:.3f} s"
        )
        if (name, strategy) == ("ekf", "reprocess"):
            one_hour_s = best * (3600.0 * 200.0) / est.stats.imu_steps
    ok = worst["ekf+reprocess"] >= 100 and worst["eskf+reprocess"] >= 50 and one_hour_s < 1.0
    print(
        f"targets: ekf+reprocess {worst['ekf+reprocess']:.0f}x (>= 100), eskf+reprocess "
        f"{worst['eskf+reprocess']:.0f}x (>= 50), 1-hour ekf reprocess replay {one_hour_s:.2f} s (< 1): "
        f"{'met' if ok else 'NOT met'}"
    )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
