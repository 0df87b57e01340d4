"""Closed-loop speed: the real-time factor of ``estwork fly`` with the filterpy backend.

    python bench/bench_fly.py [--scenario t3_3_gust] [--duration 90] [--filter ekf] [--oosm reprocess]

Flies the scenario in closed loop (:func:`estwork.sim.closed_loop.fly`: physics at 1 kHz,
IMU and controller at 100 Hz, poses at 10 Hz delivered 0.1 s late) with the position loop on
the online estimate of ``--filter`` behind ``--oosm`` (the filterpy path, set up as
``estwork fly`` sets it up: :class:`~estwork.replay.live.LiveEstimator` and the replay's
recorders), and, for comparison, on truth.  Prints the first run (numba cache load included),
then the best of ``--repeat`` warm runs as seconds of flight per second, by the wall clock and
by this process's CPU time (the same unless other processes share the core).  Target:
>= 20x on one core.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace

import numpy as np

from estwork.cli.fly import default_gains, divergence_check, flight_tuning
from estwork.config import to_mapping
from estwork.control.gain_files import ControlGains, load_gains
from estwork.filters import make_filter
from estwork.oosm import pick_options
from estwork.replay.live import LiveEstimator
from estwork.replay.recorders import CompensatedRecorder, InnovationRecorder, OnlineRecorder
from estwork.sim import load_scenario
from estwork.sim.closed_loop import ClosedLoopResult, fly
from estwork.sim.params import ScenarioParams


def _fly(sc: ScenarioParams, filter_name: str | None, oosm: str) -> ClosedLoopResult:
    """One flight as ``estwork fly`` runs it (on truth when ``filter_name`` is None)."""
    gains_name = default_gains(sc.name, None if filter_name is None else f"{filter_name}_{oosm}")
    gains = load_gains(gains_name) if gains_name else ControlGains(controller=sc.controller)
    live = None
    if filter_name is not None:
        tuning = flight_tuning(sc, filter_name, None)
        filt = make_filter(filter_name, tuning)
        n_imu = round(sc.duration_s * sc.imu.rate_hz)
        dt_ns = round(1e9 / sc.imu.rate_hz)
        imu_t_ns = sc.start_time_ns + np.arange(1, n_imu + 1, dtype=np.int64) * dt_ns
        recorders = (
            OnlineRecorder(filt, imu_t_ns, keep_pv_cov=True),
            InnovationRecorder(round(sc.duration_s * sc.pose.rate_hz) + 1),
            CompensatedRecorder(filt),
        )
        live = LiveEstimator(
            filt,
            oosm,
            np.array(tuning.initial.x0, dtype=np.float64) if tuning.initial.x0 else filt.estimate().x,
            np.diag(tuning.initial.p0_var) if tuning.initial.p0_var else filt.estimate().P,
            gate=tuning.gate,
            strategy_options=to_mapping(pick_options(oosm, {"horizon_s": 2.0, "tolerance_s": 0.02})),
            recorders=recorders,
        )
    stop = divergence_check(sc.vehicle.max_rotor_speed_radps, 1.0 / sc.imu.rate_hz)
    return fly(sc, gains, estimator=live, stop=stop)


def _timed(sc: ScenarioParams, filter_name: str | None, oosm: str, repeat: int) -> tuple[float, float, float]:
    """(first wall s, best warm wall s, best warm CPU s)."""
    t0 = time.perf_counter()
    _fly(sc, filter_name, oosm)
    first = time.perf_counter() - t0
    wall, cpu = np.inf, np.inf
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        result = _fly(sc, filter_name, oosm)
        wall = min(wall, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
        if result.stopped:
            print(f"  flight stopped {result.stopped}")
    return first, wall, cpu


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="t3_3_gust")
    parser.add_argument("--duration", type=float, default=90.0, help="flight length [s]")
    parser.add_argument("--filter", default="ekf")
    parser.add_argument("--oosm", default="reprocess")
    parser.add_argument("--repeat", type=int, default=3, help="warm runs; the best counts")
    args = parser.parse_args()
    sc = replace(load_scenario(args.scenario), duration_s=args.duration)
    rtf = 0.0
    for label, name in ((f"{args.filter}+{args.oosm} (filterpy)", args.filter), ("on truth", None)):
        first, wall, cpu = _timed(sc, name, args.oosm, args.repeat)
        print(
            f"{args.duration:g} s of {args.scenario} on {label}: first run {first:.2f} s, warm best "
            f"{wall:.2f} s wall ({args.duration / wall:.1f}x real time), {cpu:.2f} s CPU "
            f"({args.duration / cpu:.1f}x)"
        )
        if name is not None:
            rtf = args.duration / wall
    verdict = "met" if rtf >= 20 else "NOT met"
    print(f"target: {args.filter}+{args.oosm} >= 20x real time (wall): {verdict}")
    return 0 if rtf >= 20 else 1


if __name__ == "__main__":
    sys.exit(main())
