"""A filter-free check of the MH_01 / Leica clock offset: band-limited position matching.

``estwork calibrate`` finds the Leica's offset against the IMU by the eskf's innovation
likelihood (−0.148 s on MH_01's 20 s window); the Leica fitted to the ground truth gives
−0.135 s.  This script measures both offsets without a filter: the accelerometer is
rotated into the world by the ground-truth attitude (which matches the gyro at zero
lag), gravity is removed and it is integrated twice; the positions (the Leica's, or the
ground truth's prism positions ``p + R p_bs``) are shifted by a candidate offset,
interpolated onto the IMU stamps and reduced to the body origin.  Both signals pass the
same zero-phase Butterworth band-pass (4th order, ``scipy.signal.sosfiltfilt``), which
removes the double integral's drift, and the offset minimising the mean squared
difference (samples within 10 s of the ends or in a Leica gap over 0.1 s left out) is
refined by a parabola through the nearest grid points.  A pure delay gives the same
offset in every band; an offset that changes with the band is a measurement that is
filtered, not only late.

Usage::

    python bench/offset_crosscheck.py [--data ../shared/real/euroc_MH_01_easy]
        [--bands 0.2-2,0.3-3,0.5-5,1-4]
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np
from scipy.signal import butter, sosfiltfilt
from scipy.spatial.transform import Rotation, Slerp

from estwork.io import load
from estwork.typing import FloatArray, IntArray

ROOT = Path(__file__).resolve().parents[1]
P_BS_M = np.array([0.0748903, -0.0184772, -0.120209])  # leica0/sensor.yaml
G_W = np.array([0.0, 0.0, -9.81])
EDGE_S = 10.0
GAP_S = 0.1


def _double_integral(t_ns: IntArray, a_w: FloatArray) -> FloatArray:
    """Position from acceleration (trapezoid twice, zero start), shape (N, 3) [m]."""
    dt = np.diff(t_ns)[:, None] * 1e-9
    v = np.concatenate([np.zeros((1, 3)), np.cumsum(0.5 * (a_w[1:] + a_w[:-1]) * dt, axis=0)])
    return np.concatenate([np.zeros((1, 3)), np.cumsum(0.5 * (v[1:] + v[:-1]) * dt, axis=0)])


def _best_offset(
    offsets_s: FloatArray,
    t_ns: IntArray,
    p_imu: FloatArray,
    t_pos_ns: IntArray,
    p_pos: FloatArray,
    lever_w: FloatArray,
    keep: np.ndarray,
    band_hz: tuple[float, float],
) -> float:
    """The offset [s] minimising the band-passed position difference (parabola-refined)."""
    sos = butter(4, band_hz, btype="band", fs=1e9 / float(np.median(np.diff(t_ns))), output="sos")
    ref = sosfiltfilt(sos, p_imu, axis=0)
    cost = []
    for tau in offsets_s:
        shifted = t_pos_ns + round(tau * 1e9)
        p = np.column_stack([np.interp(t_ns, shifted, p_pos[:, k]) for k in range(3)]) - lever_w
        d = (sosfiltfilt(sos, p, axis=0) - ref)[keep]
        cost.append(float(np.mean(np.sum(d * d, axis=1))))
    k = int(np.argmin(cost))
    lo, hi = max(0, k - 3), min(len(cost), k + 4)
    c = np.polyfit(offsets_s[lo:hi], cost[lo:hi], 2)
    return float(-c[1] / (2.0 * c[0])) if c[0] > 0 else float(offsets_s[k])


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", type=Path, default=ROOT.parent / "shared/real/euroc_MH_01_easy")
    p.add_argument("--bands", default="0.2-2,0.3-3,0.5-5,1-4", help="comma-separated LO-HI bands [Hz]")
    args = p.parse_args()
    warnings.simplefilter("ignore")
    log = load(args.data, pose_topic="leica0", truth=args.data / "ov_data/euroc_mav/MH_01_easy.txt")
    assert log.truth is not None
    tr = log.truth
    t_tr = tr.index.to_numpy().astype(np.int64)
    slerp = Slerp((t_tr - t_tr[0]) * 1e-9, Rotation.from_quat(tr[["qx", "qy", "qz", "qw"]].to_numpy()))
    t_imu = log.imu.index.to_numpy().astype(np.int64)
    inside = (t_imu >= t_tr[0]) & (t_imu <= t_tr[-1])
    t_ns = t_imu[inside]
    rot = slerp((t_ns - t_tr[0]) * 1e-9)
    a_w = rot.apply(log.imu[["ax", "ay", "az"]].to_numpy()[inside]) + G_W
    p_imu = _double_integral(t_ns, a_w)
    lever_w = rot.apply(P_BS_M)

    t_leica = log.pose.index.to_numpy().astype(np.int64)
    p_leica = log.pose[["px", "py", "pz"]].to_numpy()
    p_prism = tr[["px", "py", "pz"]].to_numpy() + Rotation.from_quat(
        tr[["qx", "qy", "qz", "qw"]].to_numpy()
    ).apply(P_BS_M)
    after = np.clip(np.searchsorted(t_leica, t_ns), 1, len(t_leica) - 1)
    keep = (t_leica[after] - t_leica[after - 1]) <= GAP_S * 1e9
    keep &= (t_ns - t_ns[0] > EDGE_S * 1e9) & (t_ns[-1] - t_ns > EDGE_S * 1e9)

    print("band [Hz]   Leica vs IMU [s]   ground-truth prism vs IMU [s]   Leica vs ground truth [s]")
    for text in args.bands.split(","):
        lo, hi = (float(v) for v in text.split("-"))
        leica = _best_offset(
            np.arange(-0.180, -0.0999, 0.0025), t_ns, p_imu, t_leica, p_leica, lever_w, keep, (lo, hi)
        )
        truth = _best_offset(
            np.arange(-0.040, 0.0401, 0.0025), t_ns, p_imu, t_tr, p_prism, lever_w, keep, (lo, hi)
        )
        band = f"{lo:g}-{hi:g}"
        print(f"{band:<11} {leica:+.4f}{'':12} {truth:+.4f}{'':25} {leica - truth:+.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
