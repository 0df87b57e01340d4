"""Start-up time of the CLI, as whole processes launched back to back.

    python bench/bench_startup.py [--log datasets/t3_1_hover.bag] [--runs 5]

Each round launches, one after the other, ``python -c "import numpy"`` (the baseline),
``estwork --help``, ``estwork info LOG`` (the decode cache filled, as a second call finds
it) and ``estwork info LOG`` on an empty cache (a first call: decoding, in a fresh
``ESTWORK_CACHE_DIR`` each round), and keeps the best of ``--runs`` rounds of each.
Prints the wall times (and the children's CPU times, which a loaded machine inflates
less), the ratio ``estwork --help`` / ``import numpy`` (target <= 2x) and the cached
``info`` wall time (target <= 0.3 s).  ``estwork`` is run as the console script does
(``from estwork.cli import main``) with this Python, so the numbers hold for the checkout
on ``PYTHONPATH`` or the installed package.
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
ROOT = Path(__file__).resolve().parents[1]


def timed(argv: list[str], cache_dir: str | None = None) -> tuple[float, float]:
    """Wall and CPU (user + sys of the child) seconds of one process; raises when it fails.

    ``cache_dir``: the child's ``ESTWORK_CACHE_DIR`` (the inherited one when None).
    """
    env = None if cache_dir is None else {**os.environ, "ESTWORK_CACHE_DIR": cache_dir}
    before = os.times()
    t0 = time.perf_counter()
    subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    wall = time.perf_counter() - t0
    after = os.times()
    user = after.children_user - before.children_user
    return wall, user + after.children_system - before.children_system


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--log", type=Path, default=ROOT / "datasets" / "t3_1_hover.bag", help="log for info")
    parser.add_argument("--runs", type=int, default=5, help="rounds; the best of each is kept")
    args = parser.parse_args()
    info = [sys.executable, "-c", CLI, "info", str(args.log)]
    commands = {
        "python -c 'import numpy'": [sys.executable, "-c", "import numpy"],
        "estwork --help": [sys.executable, "-c", CLI, "--help"],
        f"estwork info {args.log.name}": info,
    }
    cold = f"estwork info {args.log.name} (cold)"
    timed(info)  # fills the decode cache, as a second call finds it
    best = dict.fromkeys([*commands, cold], float("inf"))
    cpu = dict.fromkeys([*commands, cold], float("inf"))
    for _ in range(args.runs):
        for name, argv in commands.items():
            wall, used = timed(argv)
            best[name], cpu[name] = min(best[name], wall), min(cpu[name], used)
        with tempfile.TemporaryDirectory(prefix="estwork-cold-") as empty:
            wall, used = timed(info, cache_dir=empty)
        best[cold], cpu[cold] = min(best[cold], wall), min(cpu[cold], used)
    for name, t in best.items():
        print(f"{name:36s} best of {args.runs}: {t:.3f} s wall, {cpu[name]:.3f} s CPU")
    numpy_s, help_s, info_s = (best[name] for name in commands)
    ratio = help_s / numpy_s
    cpu_ratio = cpu["estwork --help"] / cpu["python -c 'import numpy'"]
    print(f"CPU-time ratio --help / import numpy = {cpu_ratio:.2f}x (less sensitive to a loaded machine)")
    help_ok = ratio <= 2.0
    info_ok = info_s <= 0.3
    print(f"estwork --help / import numpy = {ratio:.2f}x (target <= 2x): {'met' if help_ok else 'NOT met'}")
    print(f"estwork info = {info_s:.3f} s (target <= 0.3 s): {'met' if info_ok else 'NOT met'}")
    return 0 if help_ok and info_ok else 1


if __name__ == "__main__":
    sys.exit(main())
