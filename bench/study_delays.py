"""Accuracy and cost of every delay strategy over simulated cases (the README's delayed-measurement table).

Cases: the shipped simulated tasks (``datasets/*.bag``), a fast kinematic trajectory,
the fast trajectory with random extra latency per message (messages overtake each
other), with dropouts (30 % of the measurements lost), and ``two_sensors``: the fast
trajectory seen by a 20 Hz pose 30 ms late and a 5 Hz position (σ 5 cm, its own mount)
250 ms late, interleaved.  For each case and
strategy: online position RMSE [m], mean NEES of the online position/velocity, and
µs per IMU step (wall time, or with ``--clock cpu`` the process's CPU time, which a
shared machine's load does not inflate; with ``--repeat N`` the cheapest of N runs); the last
columns compare with ``reprocess``.

Usage::

    python bench/study_delays.py [--filter ekf] [--duration 30] [--cases fast,jitter,...] [--clock cpu]
        [--repeat 3]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

from estwork.eval import metrics, with_nees
from estwork.filters import default_tuning, make_filter
from estwork.filters.tuning import SensorTuning
from estwork.io import Log, load
from estwork.io.log import with_pose_streams
from estwork.oosm import strategy_names
from estwork.replay import replay
from estwork.sim.kinematic import SyntheticSpec, pose_stream_from_truth, synthetic_log
from estwork.sim.params import PoseSensorParams

ROOT = Path(__file__).resolve().parents[1]


def _head(log: Log, duration_s: float) -> Log:
    """The first ``duration_s`` of a log."""
    t0 = int(log.imu.index[0])
    stop = t0 + round(duration_s * 1e9)
    truth = None if log.truth is None else log.truth[log.truth.index <= stop]
    return dataclasses.replace(
        log, imu=log.imu[log.imu.index <= stop], pose=log.pose[log.pose.index <= stop], truth=truth
    )


def _jitter(log: Log, seed: int, extra_s: float = 0.08) -> Log:
    rng = np.random.default_rng(seed)
    pose = log.pose.copy()
    pose["t_recv_ns"] = pose["t_recv_ns"].to_numpy() + rng.integers(0, round(extra_s * 1e9), len(pose))
    return dataclasses.replace(log, pose=pose)


def _dropouts(log: Log, seed: int, fraction: float = 0.3) -> Log:
    keep = np.random.default_rng(seed).random(len(log.pose)) >= fraction
    return dataclasses.replace(log, pose=log.pose[keep])


GNSS = PoseSensorParams(
    rate_hz=5.0,
    delay_s=0.25,
    position_std_m=0.05,
    p_bs_m=(-0.1, 0.05, 0.2),
    rpy_bs_rad=(0.0, 0.0, 0.0),
    topic="/gnss",
    position_only=True,
)
"""The second sensor of ``two_sensors``: a GNSS-like position."""


def _two_sensors(duration_s: float, seed: int) -> Log:
    spec = SyntheticSpec(duration_s=duration_s, omega_radps=2.0, radius_m=1.5, pose_delay_s=0.03)
    log = synthetic_log(spec, seed=seed)
    assert log.truth is not None
    return with_pose_streams(log, [pose_stream_from_truth(log.truth, GNSS, seed=seed + 1)])


def _sensor_tables(log: Log) -> tuple[SensorTuning, ...]:
    """``[[sensors]]`` tables of the later sensors of a log (their mount and σ as simulated)."""
    return tuple(
        SensorTuning(s.topic, lever_arm_m=s.p_bs or (), position_std_m=GNSS.position_std_m)
        for s in log.extra_poses
    )


def cases(duration_s: float) -> dict[str, Log]:
    """Every case by name."""
    out: dict[str, Log] = {}
    for bag in sorted((ROOT / "datasets").glob("*.bag")):
        out[bag.stem] = _head(load(bag), duration_s)
    fast = synthetic_log(SyntheticSpec(duration_s=duration_s, omega_radps=2.0, radius_m=1.5), seed=11)
    out["fast"] = fast
    out["fast_jitter"] = _jitter(fast, 12)
    out["fast_dropouts"] = _dropouts(fast, 13)
    out["two_sensors"] = _two_sensors(duration_s, 14)
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--filter", default="ekf")
    p.add_argument("--duration", type=float, default=30.0, help="seconds of each log")
    p.add_argument("--cases", default="", help="comma-separated case names (default all)")
    p.add_argument("--strategies", default=",".join(strategy_names()))
    p.add_argument("--clock", choices=("wall", "cpu"), default="wall", help="what µs/step measures")
    p.add_argument("--repeat", type=int, default=1, help="runs per strategy and case; the cheapest counts")
    args = p.parse_args()
    chosen = cases(args.duration)
    if args.cases:
        chosen = {k: v for k, v in chosen.items() if k in args.cases.split(",")}
    strategies = args.strategies.split(",")
    clock = time.process_time if args.clock == "cpu" else time.perf_counter
    print("| case | strategy | pos RMSE [m] | NEES | µs/step | RMSE / reprocess | cost / reprocess |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for name, log in chosen.items():
        rows = {}
        for s in strategies:
            tuning = default_tuning(args.filter)
            if log.meta.p_bs is not None:
                tuning = tuning.with_lever_arm(log.meta.p_bs)
            else:
                tuning = tuning.with_lever_arm(SyntheticSpec().p_bs_m)
            if log.meta.q_bs is not None:
                tuning = dataclasses.replace(tuning, sensor_rotation_xyzw=tuple(log.meta.q_bs))
            if log.extra_poses:
                tuning = dataclasses.replace(tuning, sensors=_sensor_tables(log))
            wall = float("inf")
            for _ in range(max(args.repeat, 1)):  # the same replay each time: the least disturbed counts
                t = clock()
                est = replay(log, make_filter(args.filter, tuning), s, tuning, init="truth")
                wall = min(wall, clock() - t)
            m = metrics(with_nees(est, log.truth), log.truth)
            rows[s] = (
                float(m["position_rmse_m"]),
                float(m.get("nees_mean", float("nan"))),
                1e6 * wall / max(len(log.imu), 1),
            )
        ref = rows.get("reprocess")
        for s, (rmse, nees, us) in rows.items():
            ratio = f"{rmse / ref[0]:.2f}" if ref else "-"
            cost = f"{us / ref[2]:.2f}" if ref else "-"
            print(f"| {name} | {s} | {rmse:.4f} | {nees:.2f} | {us:.0f} | {ratio} | {cost} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
