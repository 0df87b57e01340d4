"""Simulator speed: the real-time factor of 90 s of task 3.3 (physics 1 kHz, control and IMU 100 Hz).

    python bench/bench_sim.py [--duration 90]

Prints the compile-included first run, then the best of three warm runs, as seconds of
flight per second of wall time (target: >= 50x on one core).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace

from estwork.sim import load_scenario
from estwork.sim.simulate import simulate


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=90.0, help="flight length [s]")
    args = parser.parse_args()
    sc = replace(load_scenario("t3_3_gust"), duration_s=args.duration)
    t0 = time.perf_counter()
    simulate(sc)
    cold = time.perf_counter() - t0
    warm = []
    for _ in range(3):
        t0 = time.perf_counter()
        simulate(sc)
        warm.append(time.perf_counter() - t0)
    best = min(warm)
    rtf = args.duration / best
    verdict = "met" if rtf >= 50 else "NOT met"
    print(
        f"{args.duration:g} s of t3_3_gust: first run {cold:.2f} s (includes JIT or cache load), "
        f"warm best {best:.3f} s -> real-time factor {rtf:.0f}x (target >= 50x): {verdict}"
    )
    return 0 if rtf >= 50 else 1


if __name__ == "__main__":
    sys.exit(main())
