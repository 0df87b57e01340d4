"""The no-config EuRoC defaults (static densities ×10, tracker noise and stamp jitter) on MH_01 and V1.

MH_01 is fully real (ADIS16448 + Leica MS50).  ``shared/real`` has no raw Vicon stream for
V1_01/V1_02, so their position stream is made here ("semi-real"): the real IMU, and a
Leica-like 20 Hz position of the prism (MH_01's ``leica0`` lever arm and ``sensor.yaml``)
from the official ground truth plus N(0, (2 mm)²) per axis, seed 0; V1_02 has no
``imu0/sensor.yaml`` and gets V1_01's (the same ADIS16448).  Their stamps are the ground
truth's, exactly periodic, so the default resolves no stamp jitter for them; the
"jitter T/√12 forced" row shows what the jitter would cost a stream whose stamps are exact.
Each log is replayed (eskf, reprocess, ``--init truth``, fast backend: equal to filterpy
within 1e-9) with the defaults a run without ``--config`` resolves, without the stamp
jitter (the earlier default), with it forced, and with the IMU white-noise densities scaled
to other multiples of the datasheet.

Usage::

    python bench/euroc_defaults.py [--real ../shared/real] [--work /tmp/euroc_defaults]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import shutil
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from estwork.eval import metrics, with_nees
from estwork.filters.tuning import Tuning
from estwork.io import Log, load
from estwork.io.sensors import STATIC_NOISE_INFLATION, describe_log
from estwork.oosm import pick_options
from estwork.replay import replay
from estwork.replay.sources import data_layer, resolve_tuning

P_BS_LEICA = np.array([7.48903e-02, -1.84772e-02, -1.20209e-01])
VARIANTS = {  # label: (accel, gyro) multiple of the datasheet density, stamp jitter
    "default": (10.0, 10.0, "default"),
    "no stamp jitter (earlier default)": (10.0, 10.0, "off"),
    "jitter T/√12 forced": (10.0, 10.0, "period"),
    "IMU datasheet x1": (1.0, 1.0, "default"),
    "IMU x3 both": (3.0, 3.0, "default"),
    "IMU x30 both": (30.0, 30.0, "default"),
    "IMU accel x10, gyro x1": (10.0, 1.0, "default"),
}
"""The IMU factors vary with the resolved stamp jitter; ``off``: 0, ``period``: T/√12 of the
pose stream's median period whatever its stamps show."""


def semi_real(real: Path, work: Path, name: str, imu_dir: Path, gt: pd.DataFrame, sigma_m: float) -> Path:
    """A EuRoC folder: the real IMU, a synthetic Leica from ``gt`` (t_ns, p xyz, q xyzw)."""
    out = work / name / "mav0"
    shutil.rmtree(work / name, ignore_errors=True)
    (out / "imu0").mkdir(parents=True)
    (out / "leica0").mkdir()
    (out / "imu0" / "data.csv").symlink_to(imu_dir / "data.csv")
    shutil.copy(real / "euroc_V1_01_easy/mav0/imu0/sensor.yaml", out / "imu0" / "sensor.yaml")
    shutil.copy(real / "euroc_MH_01_easy/mav0/leica0/sensor.yaml", out / "leica0" / "sensor.yaml")
    from scipy.spatial.transform import Rotation

    g = gt.iloc[::10]  # 200 Hz -> 20 Hz
    rng = np.random.default_rng(0)
    p = g[["px", "py", "pz"]].to_numpy()
    prism = p + Rotation.from_quat(g[["qx", "qy", "qz", "qw"]].to_numpy()).apply(P_BS_LEICA)
    prism += rng.normal(0.0, sigma_m, prism.shape)
    cols = {"#timestamp [ns]": g["t_ns"].to_numpy()}
    cols |= {f"p_RS_R_{a} [m]": prism[:, i] for i, a in enumerate("xyz")}
    pd.DataFrame(cols).to_csv(out / "leica0" / "data.csv", index=False, float_format="%.9f")
    return work / name


def logs(real: Path, work: Path) -> dict[str, Log]:
    """MH_01 (Leica, stamps −0.135 s) and the semi-real V1_01 and V1_02."""
    mh = real / "euroc_MH_01_easy"
    out = {"MH_01": load(mh, pose_time_offset_s=-0.135, truth=mh / "ov_data/euroc_mav/MH_01_easy.txt")}
    tum = np.loadtxt(real / "euroc_V1_01_easy/ov_data/euroc_mav/V1_01_easy_original.txt")
    gt1 = pd.DataFrame(tum[:, 1:], columns=["px", "py", "pz", "qx", "qy", "qz", "qw"])
    gt1["t_ns"] = [round(v * 1e5) * 10_000 for v in tum[:, 0]]
    v101 = semi_real(real, work, "v101", real / "euroc_V1_01_easy/mav0/imu0", gt1, 0.002)
    out["V1_01"] = load(v101, truth=real / "euroc_V1_01_easy/ov_data/euroc_mav/V1_01_easy_original.txt")
    raw = pd.read_csv(real / "euroc_V1_02_medium/V102_groundtruth.csv").to_numpy()
    imu_end = int(pd.read_csv(real / "euroc_V1_02_medium/mav0/imu0/data.csv").to_numpy()[-1, 0])
    raw = raw[raw[:, 0].astype(np.int64) <= imu_end]
    gt2 = pd.DataFrame(raw[:, [1, 2, 3, 5, 6, 7, 4]], columns=["px", "py", "pz", "qx", "qy", "qz", "qw"])
    gt2["t_ns"] = raw[:, 0].astype(np.int64)
    v102 = semi_real(real, work, "v102", real / "euroc_V1_02_medium/mav0/imu0", gt2, 0.002)
    out["V1_02"] = load(v102, truth=real / "euroc_V1_02_medium/V102_groundtruth.csv")
    return out


def scaled(tuning: Tuning, accel: float, gyro: float, jitter_s: float) -> Tuning:
    """``tuning`` with its (already inflated) white-noise densities rescaled by ``accel``, ``gyro``
    and its stamp jitter set to ``jitter_s`` [s]."""
    p = tuning.process
    k = 1.0 / STATIC_NOISE_INFLATION
    return dataclasses.replace(
        tuning,
        process=dataclasses.replace(
            p,
            accel_noise_density_mps2_per_rthz=p.accel_noise_density_mps2_per_rthz * accel * k,
            gyro_noise_density_radps_per_rthz=p.gyro_noise_density_radps_per_rthz * gyro * k,
        ),
        measurement=dataclasses.replace(tuning.measurement, stamp_jitter_s=jitter_s),
    )


def main() -> None:
    """Print one table row per log and variant."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--real", type=Path, default=Path("../shared/real"))
    ap.add_argument("--work", type=Path, default=Path("/tmp/euroc_defaults"))
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    print("| log | variant | stamp jitter [ms] | pos RMSE [mm] | NEES in band | NEES mean | NIS mean |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for name, log in logs(args.real.resolve(), args.work).items():
        base = resolve_tuning("eskf", data=data_layer(describe_log(log), log)).tuning
        period_s = float(np.median(np.diff(log.pose.index.to_numpy()))) * 1e-9
        jitters = {"default": base.measurement.stamp_jitter_s, "off": 0.0, "period": period_s / math.sqrt(12)}
        for label, (ka, kg, jitter) in VARIANTS.items():
            est = replay(
                log, "eskf", "reprocess", scaled(base, ka, kg, jitters[jitter]), init="truth",
                strategy_options=pick_options("reprocess", {"horizon_s": 2.0}), backend="fast",
            )  # fmt: skip
            m = metrics(with_nees(est, log.truth), log.truth)
            print(
                f"| {name} | {label} | {1e3 * jitters[jitter]:.1f} | {1e3 * m['position_rmse_m']:.2f} "
                f"| {m['nees_in_band_fraction']:.3f} | {m['nees_mean']:.1f} | {m['nis_mean']:.2f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
