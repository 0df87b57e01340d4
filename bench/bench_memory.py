"""Peak memory of a long replay against the size of what it writes.

    python bench/bench_memory.py [--minutes 60] [--filter ekf] [--oosm reprocess] [--backend fast]

Writes the 200 Hz log of ``bench/bench_load.py`` (IMU with orientation, 20 Hz poses 0.1 s late)
as an estwork Parquet folder, then runs ``estwork replay LOG -o RUN`` in a fresh process and
prints that process's peak resident memory (``VmHWM``), the peak of the Python/numpy heap
(``tracemalloc``, a second run: numpy and pandas buffers are traced, the interpreter's code
and the libraries' static memory are not), and the size of the outputs: the frames of
``estimates*.parquet`` and ``innovations.parquet`` in memory (``memory_usage(deep=True)``)
and the run folder on disk.  Target: peak below 3x the outputs.  A process that only imports
what the replay imports and loads the log gives the fixed part.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_load import synthetic_log

from estwork.io import save

CHILD = """
import json, sys, tracemalloc
trace = sys.argv[1] == "trace"
argv = json.loads(sys.argv[2])
if trace:
    tracemalloc.start()
from estwork.cli import main
if argv[0] == "load-only":
    import estwork.cli.replay, estwork.replay, estwork.eval, estwork.fast.api
    from estwork.io import load
    log = load(argv[1], cache=False)
    code = 0
else:
    code = main(argv)
peak_kb = next(int(ln.split()[1]) for ln in open("/proc/self/status") if ln.startswith("VmHWM:"))
traced = tracemalloc.get_traced_memory()[1] if trace else 0
print(json.dumps({"code": code, "vmhwm_mb": peak_kb / 1024, "traced_peak_mb": traced / 2**20}))
"""


def child(argv: list[str], *, trace: bool) -> dict[str, float]:
    """Run ``estwork ARGV`` (or ``load-only LOG``) in a fresh process; its peak memory [MB]."""
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, "trace" if trace else "plain", json.dumps(argv)],
        capture_output=True,
        text=True,
        check=True,
    )
    result: dict[str, float] = json.loads(proc.stdout.strip().splitlines()[-1])
    return result


def output_mb(run: Path) -> tuple[float, float]:
    """In-memory size of the run's output frames and on-disk size of the folder [MB]."""
    import pandas as pd

    frames = sorted(run.glob("*.parquet"))
    in_memory = sum(int(pd.read_parquet(f).memory_usage(deep=True, index=True).sum()) for f in frames)
    on_disk = sum(f.stat().st_size for f in run.rglob("*") if f.is_file())
    return in_memory / 2**20, on_disk / 2**20


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=60.0, help="length of the log [min]")
    parser.add_argument("--filter", default="ekf", help="filter")
    parser.add_argument("--oosm", default="reprocess", help="delay strategy")
    parser.add_argument("--backend", default="fast", help="replay backend (fast keeps an hour short)")
    parser.add_argument("--no-trace", action="store_true", help="skip the tracemalloc run (slow)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="estwork-mem-") as tmp:
        log_path = save(synthetic_log(args.minutes), Path(tmp) / "log", format="parquet")
        n_imu = round(args.minutes * 60 * 200)
        base = child(["load-only", str(log_path)], trace=False)
        replay = [
            "replay", str(log_path), "--filter", args.filter, "--oosm", args.oosm,
            "--backend", args.backend, "--init", "data", "--quiet", "--no-cache",
        ]  # fmt: skip
        plain = child([*replay, "-o", str(Path(tmp) / "run")], trace=False)
        if plain["code"] != 0:
            print(f"replay failed with exit code {plain['code']}")
            return 1
        out_mem, out_disk = output_mb(Path(tmp) / "run")
        traced = None if args.no_trace else child([*replay, "-o", str(Path(tmp) / "run2")], trace=True)
    print(
        f"{args.minutes:g} min log ({n_imu} IMU steps), estwork replay --filter {args.filter} "
        f"--oosm {args.oosm} --backend {args.backend}:"
    )
    print(f"  outputs: {out_mem:.1f} MB as frames in memory, {out_disk:.1f} MB on disk")
    print(f"  imports + loading the log alone: peak RSS {base['vmhwm_mb']:.0f} MB")
    ratio = plain["vmhwm_mb"] / out_mem
    print(f"  replay peak RSS {plain['vmhwm_mb']:.0f} MB = {ratio:.2f}x the outputs in memory")
    extra = (plain["vmhwm_mb"] - base["vmhwm_mb"]) / out_mem
    print(f"  replay peak RSS above imports + log: {extra:.2f}x the outputs")
    if traced is not None:
        print(
            f"  tracemalloc peak (Python + numpy heap): {traced['traced_peak_mb']:.0f} MB = "
            f"{traced['traced_peak_mb'] / out_mem:.2f}x the outputs"
        )
    ok = ratio < 3.0
    print(f"peak RSS / outputs = {ratio:.2f}x (target < 3x): {'met' if ok else 'NOT met'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
