"""−log L of the innovations around a tuning, one parameter at a time (identifiability check).

Replays the logs (fast backend, reprocess, ``--init truth``) with the tuning, then with
one parameter scaled by each factor, the others held, and prints the change of −log L
summed over the logs [nats]: a value below 0 means the data prefer the scaled value.
The README's figure8 paragraph used ``--filter ekf`` and ``--filter eskf`` on
``datasets/figure8.bag`` and four more ``estwork simulate figure8 --seed N`` logs
(N = 1…4), and on one of 300 s (``--seed 5 --duration 300``).

Usage::

    python bench/tune_profile.py LOG... [--filter ekf] [--config estwork/filters/tunings/euroc_c3_sim.toml]
        [--params accel_noise,accel_bias_rw]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import warnings
from pathlib import Path

import numpy as np

from estwork.filters.tuning import load_tuning
from estwork.io import load
from estwork.oosm import pick_options
from estwork.tune import Objective, TuneLog
from estwork.tune.params import param_values

FACTORS = {
    "accel_noise": (0.1, 0.3, 0.5, 1.5, 3.0, 10.0),
    "accel_bias_rw": (0.3, 0.5, 0.67, 1.5, 2.0, 3.0),
}
OTHER_FACTORS = (0.1, 0.3, 0.5, 1.5, 3.0, 10.0)
"""Factors of a parameter ``--params`` names that :data:`FACTORS` does not list."""


def main() -> None:
    """Print the profile rows."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("logs", nargs="+", type=Path)
    ap.add_argument("--filter", default="ekf")
    ap.add_argument("--config", type=Path, default=Path("estwork/filters/tunings/euroc_c3_sim.toml"))
    ap.add_argument("--params", default=",".join(FACTORS), help="comma-separated parameters to profile")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    logs = []
    for path in args.logs:
        log = load(path, progress=False)
        tuning = dataclasses.replace(
            load_tuning(args.config),
            lever_arm_m=log.meta.p_bs or (),
            sensor_rotation_xyzw=log.meta.q_bs or (),
        )
        logs.append(TuneLog(str(path), log, tuning))
    names = tuple(n.strip() for n in args.params.split(",") if n.strip())
    obj = Objective(
        logs, args.filter, "reprocess", names, init="truth",
        strategy_options=pick_options("reprocess", {"horizon_s": 2.0}), backend="fast",
    )  # fmt: skip
    theta = np.log(param_values(logs[0].tuning, names))
    f0 = obj(theta)
    for i, name in enumerate(names):
        for k in FACTORS.get(name, OTHER_FACTORS):
            th = theta.copy()
            th[i] += math.log(k)
            print(f"{args.filter} {name} ×{k:g}: Δ(−log L) = {obj(th) - f0:+.2f} nats", flush=True)


if __name__ == "__main__":
    main()
