"""Simulator speed: the real-time factor of ``estwork simulate`` as a whole process, and of the loop alone.

    python bench/bench_sim.py [--scenario t3_2_wind] [--runs 3]

1. Whole process (target >= 50x): ``estwork simulate SCENARIO -o OUT.bag`` launched
   ``--runs`` times back to back (Python start, imports, flight, sensors, bag writing): the best
   wall time, and the best CPU time (user + sys of the child), which a loaded machine inflates less.
2. In process: the first ``simulate()`` call (JIT cache load) and the best of ``--runs`` warm calls.

Flight seconds per second of wall time are printed for both.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CLI = "import sys; from estwork.cli import main; sys.exit(main())"


def process_run(argv: list[str]) -> tuple[float, float]:
    """Wall and CPU (user + sys) seconds of one child process; raises when it fails."""
    before = os.times()
    t0 = time.perf_counter()
    subprocess.run(argv, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = os.times()
    cpu = (after.children_user - before.children_user) + (after.children_system - before.children_system)
    return wall, cpu


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="t3_2_wind", help="shipped scenario")
    parser.add_argument("--runs", type=int, default=3, help="runs of each measurement; the best is kept")
    args = parser.parse_args()

    from estwork.sim import load_scenario
    from estwork.sim.simulate import simulate

    sc = load_scenario(args.scenario)
    duration_s = sc.duration_s
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "flight.bag"
        argv = [sys.executable, "-c", CLI, "simulate", args.scenario, "-o", str(out), "--force", "--quiet"]
        runs = [process_run(argv) for _ in range(args.runs)]
    wall, cpu = min(w for w, _ in runs), min(c for _, c in runs)
    rtf = duration_s / wall
    t0 = time.perf_counter()
    simulate(sc)
    first = time.perf_counter() - t0
    warm = []
    for _ in range(args.runs):
        t0 = time.perf_counter()
        simulate(sc)
        warm.append(time.perf_counter() - t0)
    best = min(warm)
    verdict = "met" if rtf >= 50 else "NOT met"
    print(
        f"estwork simulate {args.scenario} ({duration_s:g} s), whole process, best of {args.runs}: "
        f"{wall:.2f} s wall (best CPU {cpu:.2f} s) -> real-time factor {rtf:.0f}x "
        f"({duration_s / cpu:.0f}x of CPU time); target >= 50x: {verdict}"
    )
    print(
        f"simulate() in process: first call {first:.2f} s (JIT cache load), warm best {best:.3f} s "
        f"-> {duration_s / best:.0f}x"
    )
    return 0 if rtf >= 50 else 1


if __name__ == "__main__":
    sys.exit(main())
