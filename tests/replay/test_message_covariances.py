"""A log whose IMU messages carry their covariances replays without --config as a matched tuning does.

The log's IMU is ten times noisier than the filters' defaults assume (a fast circle, 200 Hz IMU,
10 Hz poses 80 ms late), so the defaults alone are far off; the messages state the noise, and a
replay without ``--config`` must then come within 1.2× of the hand-matched tuning's position RMSE.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from estwork.cli import main
from estwork.io import Log, save
from estwork.sim.kinematic import SyntheticSpec, synthetic_log

SPEC = SyntheticSpec(
    duration_s=30.0,
    imu_rate_hz=200.0,
    pose_rate_hz=10.0,
    pose_delay_s=0.08,
    radius_m=2.0,
    omega_radps=1.5,
    accel_noise_std_mps2=0.3,
    gyro_noise_std_radps=0.02,
)


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    """The log with IMU covariances, the same log without them, and the matched tuning."""
    folder = tmp_path_factory.mktemp("covariances")
    log = synthetic_log(SPEC, seed=3)
    imu = log.imu.copy()
    for axis in "xyz":
        imu[f"var_w{axis}"] = SPEC.gyro_noise_std_radps**2  # per-sample variances, as a driver writes them
        imu[f"var_a{axis}"] = SPEC.accel_noise_std_mps2**2
    with_cov = save(Log(imu, log.pose, log.truth, log.meta), folder / "cov.bag", format="ros1")
    plain = save(log, folder / "plain.bag", format="ros1")
    dt_s = 1.0 / SPEC.imu_rate_hz
    matched = folder / "matched.toml"
    matched.write_text(
        "[process]\n"
        f"accel_noise_density_mps2_per_rthz = {SPEC.accel_noise_std_mps2 * math.sqrt(dt_s)!r}\n"
        f"gyro_noise_density_radps_per_rthz = {SPEC.gyro_noise_std_radps * math.sqrt(dt_s)!r}\n"
    )
    return with_cov, plain, matched


def _metrics(bag: Path, out: Path, filter_name: str, *extra: str) -> dict[str, float]:
    argv = ["replay", str(bag), "--filter", filter_name, "--oosm", "reprocess", "--init", "truth"]
    assert main([*argv, "--quiet", "-o", str(out), *extra]) == 0
    metrics: dict[str, float] = json.loads((out / "metrics.json").read_text())
    return metrics


@pytest.mark.parametrize("filter_name", ["ekf", "eskf"])
def test_imu_covariances_give_the_matched_tunings_accuracy_without_a_config(
    bags: tuple[Path, Path, Path], tmp_path: Path, filter_name: str
) -> None:
    with_cov, plain, matched = bags
    from_messages = _metrics(with_cov, tmp_path / "cov", filter_name)
    hand = _metrics(plain, tmp_path / "matched", filter_name, "--config", str(matched))
    defaults = _metrics(plain, tmp_path / "plain", filter_name)
    assert from_messages["position_rmse_m"] <= 1.2 * hand["position_rmse_m"]
    assert from_messages["nees_in_band_fraction"] >= 0.9
    # the log is one where the filter's own defaults fail: the covariances made the difference
    assert defaults["position_rmse_m"] > 1.5 * hand["position_rmse_m"]
    assert defaults["nees_in_band_fraction"] < 0.5
