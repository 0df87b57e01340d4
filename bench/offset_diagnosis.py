"""Where the MH_01 / Leica clock-offset estimate comes from: likelihood curves with inputs replaced.

``estwork calibrate`` finds the Leica's offset by the innovation likelihood of the
eskf (−0.148 s on MH_01), while the Leica fitted to the ground truth gives −0.135 s.
Each variant replaces one input by a ground-truth-consistent one and scores the same
window with the same search internals (``estwork.eval.time_offset``), on a 5 ms grid
with a parabola through the curve:

- ``base``: the data as they are (README command's tuning);
- ``truth_attitude``: the ``ekf`` with the ground-truth attitude as the IMU's orientation;
- ``gt_positions``: the Leica replaced by ground-truth prism positions at −0.135 s (+2 mm noise);
- ``gt_imu``: additionally, the accelerometer synthesised from the ground truth
  (Savitzky–Golay second derivative of the positions, rotated into the body);
- ``gt_imu_white``: as ``gt_imu`` plus white noise of the real accelerometer's size (0.4 m/s²).

Usage::

    python bench/offset_diagnosis.py VARIANT [--data ../shared/real/euroc_MH_01_easy]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import warnings
from pathlib import Path

import numpy as np
from scipy.signal import savgol_filter
from scipy.spatial.transform import Rotation, Slerp

from estwork.eval.time_offset import OffsetSearch, _Scorer
from estwork.io import Log, load
from estwork.io.sensors import describe_log
from estwork.replay.sources import data_layer, resolve_tuning

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "estwork/filters/tunings/euroc_adis16448.toml"
P_BS_M = np.array([0.0748903, -0.0184772, -0.120209])  # leica0/sensor.yaml
GT_OFFSET_NS = -135_000_000  # the Leica fitted to the ground truth
VARIANTS = ("base", "truth_attitude", "gt_positions", "gt_imu", "gt_imu_white")


def _gt_positions(log: Log) -> Log:
    """Leica replaced by ground-truth prism positions at the −0.135 s offset, 2 mm white noise."""
    assert log.truth is not None
    tr = log.truth
    t_tr = tr.index.to_numpy().astype(np.int64)
    slerp = Slerp((t_tr - t_tr[0]) * 1e-9, Rotation.from_quat(tr[["qx", "qy", "qz", "qw"]].to_numpy()))
    t_gt = log.pose.index.to_numpy().astype(np.int64) + GT_OFFSET_NS
    ok = (t_gt > t_tr[0]) & (t_gt < t_tr[-1])
    p = np.column_stack([np.interp(t_gt[ok], t_tr, tr[c].to_numpy()) for c in ("px", "py", "pz")])
    p += slerp((t_gt[ok] - t_tr[0]) * 1e-9).apply(P_BS_M)
    p += np.random.default_rng(1).normal(0.0, 0.002, p.shape)
    pose = log.pose[ok].copy()
    pose[["px", "py", "pz"]] = p
    return dataclasses.replace(log, pose=pose)


def _gt_imu(log: Log, noise_std_mps2: float) -> Log:
    """IMU on the ground-truth grid with the accelerometer synthesised from it (gyro kept)."""
    assert log.truth is not None
    tr = log.truth
    rot = Rotation.from_quat(tr[["qx", "qy", "qz", "qw"]].to_numpy())
    a_w = savgol_filter(tr[["px", "py", "pz"]].to_numpy(), 21, 3, deriv=2, delta=0.005, axis=0)
    f_b = rot.inv().apply(a_w - np.array([0.0, 0.0, -9.81]))
    if noise_std_mps2:
        f_b = f_b + np.random.default_rng(7).normal(0.0, noise_std_mps2, f_b.shape)
    imu = log.imu.reindex(tr.index, method="nearest").copy()
    imu["t_recv_ns"] = tr.index.to_numpy()
    imu[["ax", "ay", "az"]] = f_b
    return dataclasses.replace(log, imu=imu)


def _truth_attitude(log: Log) -> Log:
    """The ground-truth attitude as the IMU's orientation output (for the ``ekf``)."""
    assert log.truth is not None
    tr = log.truth
    t_tr = tr.index.to_numpy().astype(np.int64)
    slerp = Slerp((t_tr - t_tr[0]) * 1e-9, Rotation.from_quat(tr[["qx", "qy", "qz", "qw"]].to_numpy()))
    t_i = log.imu.index.to_numpy().astype(np.int64)
    ok = (t_i >= t_tr[0]) & (t_i <= t_tr[-1])
    imu = log.imu[ok].copy()
    q = slerp((t_i[ok] - t_tr[0]) * 1e-9).as_quat()
    for k, c in enumerate(("qx", "qy", "qz", "qw")):
        imu[c] = q[:, k]
    return dataclasses.replace(log, imu=imu)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("variant", choices=VARIANTS)
    p.add_argument("--data", type=Path, default=ROOT.parent / "shared/real/euroc_MH_01_easy")
    args = p.parse_args()
    warnings.simplefilter("ignore")
    log = load(args.data, pose_topic="leica0", truth=args.data / "ov_data/euroc_mav/MH_01_easy.txt")
    filt = "eskf"
    overrides: dict[str, tuple[object, str]] = {"lever_arm_m": (list(P_BS_M), "bench")}
    if args.variant == "truth_attitude":
        log, filt = _truth_attitude(log), "ekf"
        overrides["initial.p0_var"] = ([1e-4] * 3 + [1e-2] * 3 + [4e-2] * 3, "bench")
    if args.variant.startswith("gt_"):
        log = _gt_positions(log)
    if args.variant.startswith("gt_imu"):
        log = _gt_imu(log, 0.4 if args.variant.endswith("white") else 0.0)
    layer = data_layer(describe_log(log), log)
    tuning = resolve_tuning(filt, config=CONFIG, data=layer, overrides=overrides).tuning
    score = _Scorer(log, tuning, OffsetSearch(filter=filt, init="truth"))
    taus = np.arange(-0.160, -0.1149, 0.005)
    values = [score(float(t)) for t in taus]
    for tau, value in zip(taus, values, strict=True):
        print(f"{args.variant} {tau:+.3f} s  log L {value:.2f}", flush=True)
    c = np.polyfit(taus, values, 2)
    print(f"{args.variant}: peak {-c[1] / (2 * c[0]):+.4f} s ({score.measurements} measurements)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
