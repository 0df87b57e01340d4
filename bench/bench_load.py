"""Bag loading throughput: ``estwork.io.load`` against a plain rosbags deserialize loop.

Generates a long bag (default 1 hour of 200 Hz IMU and 20 Hz poses) as ROS 1 and
as ROS 2 MCAP, then, in the same process, times

- ``estwork.io.load(path, cache=False)`` (bulk decoding), and
- the loop a user would write with rosbags: ``AnyReader.messages`` +
  ``deserialize`` + reading the stamp and fields of every message,

and prints messages per second for both and their ratio (target: >= 5x).  The
resident memory of a load is measured in a fresh subprocess (target: < 300 MB).

    python bench/bench_load.py [--minutes 60] [--out DIR] [--keep]
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from estwork.io import Log, LogMeta, load, save
from estwork.io.schema import make_frame

IMU_HZ = 200
POSE_HZ = 20
T0_NS = 1_700_000_000_000_000_000


def synthetic_log(minutes: float, seed: int = 0) -> Log:
    """IMU at 200 Hz with orientation and poses at 20 Hz arriving 100 ms late."""
    rng = np.random.default_rng(seed)
    n_imu = int(minutes * 60 * IMU_HZ)
    n_pose = int(minutes * 60 * POSE_HZ)
    t_imu = T0_NS + np.arange(n_imu, dtype=np.int64) * (1_000_000_000 // IMU_HZ)
    t_pose = T0_NS + np.arange(n_pose, dtype=np.int64) * (1_000_000_000 // POSE_HZ)
    q = rng.normal(size=(n_imu, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    imu = make_frame(
        t_imu,
        {
            "t_recv_ns": t_imu + 1_000_000,
            **{c: rng.normal(0, 0.1, n_imu) for c in ("wx", "wy", "wz")},
            "ax": rng.normal(0, 0.2, n_imu),
            "ay": rng.normal(0, 0.2, n_imu),
            "az": rng.normal(9.81, 0.2, n_imu),
            "qx": q[:, 0],
            "qy": q[:, 1],
            "qz": q[:, 2],
            "qw": q[:, 3],
        },
    )
    qp = rng.normal(size=(n_pose, 4))
    qp /= np.linalg.norm(qp, axis=1, keepdims=True)
    pose = make_frame(
        t_pose,
        {
            "t_recv_ns": t_pose + 100_000_000,
            **{c: rng.normal(0, 1, n_pose) for c in ("px", "py", "pz")},
            "qx": qp[:, 0],
            "qy": qp[:, 1],
            "qz": qp[:, 2],
            "qw": qp[:, 3],
        },
    )
    meta = LogMeta(imu_topic="/imu", pose_topic="/pose", frame_ids={"imu": "imu", "pose": "world"})
    return Log(imu, pose, None, meta)


def rosbags_loop(path: Path) -> int:
    """The per-message rosbags baseline: deserialize every message and read its fields."""
    from rosbags.highlevel import AnyReader

    stamps: list[int] = []
    values: list[tuple[float, ...]] = []
    with AnyReader([path]) as reader:
        for conn, t_log_ns, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            stamps.append(stamp - t_log_ns)
            if conn.msgtype == "sensor_msgs/msg/Imu":
                w, a, o = msg.angular_velocity, msg.linear_acceleration, msg.orientation
                values.append((w.x, w.y, w.z, a.x, a.y, a.z, o.x, o.y, o.z, o.w))
            else:
                p, o = msg.pose.position, msg.pose.orientation
                values.append((p.x, p.y, p.z, o.x, o.y, o.z, o.w))
    return len(stamps)


# VmHWM is the peak of this process image only; ru_maxrss would include what the child
# shared with this (large) parent before exec.
_PEAK = (
    "import resource\n"
    "def peak():\n"
    "    try:\n"
    "        for line in open('/proc/self/status'):\n"
    "            if line.startswith('VmHWM:'):\n"
    "                return int(line.split()[1]) / 1024\n"
    "    except OSError:\n"
    "        pass\n"
    "    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024\n"
)


def peak_rss_mb(path: Path | None) -> float:
    """Peak resident memory [MB] of a fresh process that imports estwork and loads ``path``."""
    load_line = f"e.load({str(path)!r}, cache=False)\n" if path is not None else ""
    code = _PEAK + "import estwork.io as e\n" + load_line + "print(peak())\n"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=60.0, help="length of the bag [min]")
    parser.add_argument("--out", type=Path, default=None, help="folder for the bags (temporary)")
    parser.add_argument("--keep", action="store_true", help="keep the generated bags")
    args = parser.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="estwork-bench-"))
    out.mkdir(parents=True, exist_ok=True)
    log = synthetic_log(args.minutes)
    n_msgs = len(log.imu) + len(log.pose)
    print(
        f"bag: {args.minutes:g} min, {len(log.imu)} IMU at {IMU_HZ} Hz + {len(log.pose)} poses "
        f"at {POSE_HZ} Hz = {n_msgs} messages"
    )
    print(f"import estwork.io alone: {peak_rss_mb(None):.0f} MB resident")
    ok = True
    try:
        for fmt, name in (("ros1", "bench.bag"), ("mcap", "bench_mcap")):
            path = out / name
            if path.exists():
                shutil.rmtree(path) if path.is_dir() else path.unlink()
            t0 = time.perf_counter()
            save(log, path, format=fmt)
            write_s = time.perf_counter() - t0
            t0 = time.perf_counter()
            loaded = load(path, cache=False)
            est_s = time.perf_counter() - t0
            assert len(loaded.imu) == len(log.imu)
            assert len(loaded.pose) == len(log.pose)
            t0 = time.perf_counter()
            counted = rosbags_loop(path)
            ref_s = time.perf_counter() - t0
            assert counted == n_msgs
            t0 = time.perf_counter()
            load(path)  # fills the cache
            t0 = time.perf_counter()
            load(path)
            cached_s = time.perf_counter() - t0
            rss = peak_rss_mb(path)
            ratio = ref_s / est_s
            ok &= ratio >= 5.0 and rss < 300.0
            print(
                f"{fmt:5s} write {write_s:6.1f} s | estwork.io.load {n_msgs / est_s:10.0f} msg/s "
                f"({est_s:5.2f} s) | rosbags deserialize loop {n_msgs / ref_s:9.0f} msg/s "
                f"({ref_s:5.2f} s) | ratio {ratio:5.1f}x | cached load {cached_s:5.2f} s "
                f"({cached_s / est_s:.2f} of first) | peak RSS {rss:4.0f} MB"
            )
    finally:
        if not args.keep and args.out is None:
            shutil.rmtree(out, ignore_errors=True)
    print(f"target (>= 5x rosbags, < 300 MB): {'met' if ok else 'NOT met'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
