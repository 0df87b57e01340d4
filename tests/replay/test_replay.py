"""The replay engine: consistency with a matched tuning, divergence, bad input."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from estwork.errors import DataError, FilterError
from estwork.eval import chi2_band, metrics
from estwork.filters import Tuning, make_filter, names
from estwork.filters.tuning import InitialTuning, MeasurementTuning, ProcessTuning
from estwork.io import Log
from estwork.replay import DivergenceError, replay
from estwork.sim.kinematic import SyntheticSpec, synthetic_log
from tests.conftest import exploding_filter

SPEC = SyntheticSpec(duration_s=20.0)
# the synthetic IMU's per-sample noise as densities: σ_d = σ_sample / √rate
MATCHED = Tuning(
    process=ProcessTuning(
        accel_noise_density_mps2_per_rthz=SPEC.accel_noise_std_mps2 / np.sqrt(SPEC.imu_rate_hz),
        gyro_noise_density_radps_per_rthz=SPEC.gyro_noise_std_radps / np.sqrt(SPEC.imu_rate_hz),
        accel_bias_rw_mps3_per_rthz=1e-5,
        gyro_bias_rw_radps2_per_rthz=1e-6,
        lever_arm_rw_m_per_rthz=0.0,
    ),
    measurement=MeasurementTuning(
        position_std_m=SPEC.pose_noise_std_m, orientation_std_rad=SPEC.pose_noise_std_rad
    ),
    lever_arm_m=SPEC.p_bs_m,
)


def _spec_for(name: str) -> SyntheticSpec:
    if name == "ekf-nobias":  # a filter without a bias state is consistent only without a bias
        return replace(SPEC, accel_bias_mps2=(0.0, 0.0, 0.0))
    if name == "ukf-eskf":
        return replace(SPEC, duration_s=8.0)  # 31 sigma points a step: keep it short
    return SPEC


def _tuning_for(name: str) -> Tuning:
    if name == "ekf-lever":
        p0 = (1e-4,) * 3 + (1e-2,) * 3 + (1e-2,) * 3 + (1e-8,) * 3  # the lever arm is known at the start
        return replace(MATCHED, initial=InitialTuning(p0_var=p0))
    return MATCHED


@pytest.mark.slow
@pytest.mark.parametrize("name", names(), ids=names())
def test_nees_stays_in_the_95_percent_band_with_a_matched_tuning(name: str) -> None:
    log = synthetic_log(_spec_for(name), seed=0)
    tuning = _tuning_for(name)
    est = replay(log, make_filter(name, tuning), "reprocess", tuning, init="truth")
    m = metrics(est, log.truth)
    assert m["nees_in_band_fraction"] >= 0.90, m
    assert 0.85 <= m["nis_in_band_fraction"] <= 1.0, m
    lo, hi = chi2_band(6)
    assert lo < m["nees_mean"] < hi


def test_a_filter_that_needs_imu_orientation_names_the_alternative(flight: Log) -> None:
    no_q = Log(flight.imu.drop(columns=["qx", "qy", "qz", "qw"]), flight.pose, flight.truth, flight.meta)
    with pytest.raises(FilterError, match=r"'ekf' takes the attitude from the IMU.*use eskf or ukf-eskf"):
        replay(no_q, make_filter("ekf"), "reprocess", Tuning())
    est = replay(no_q, make_filter("eskf", MATCHED), "reprocess", MATCHED, init="data")
    assert len(est.states) == len(flight.imu)


def test_init_truth_without_truth_says_what_to_do(flight: Log) -> None:
    bare = Log(flight.imu, flight.pose, None, flight.meta)
    with pytest.raises(DataError, match=r"--init truth needs ground truth.*--init data"):
        replay(bare, make_filter("eskf"), "reprocess", Tuning(), init="truth")


def test_init_from_data_starts_at_the_first_measurement(flight: Log) -> None:
    est = replay(flight, make_filter("eskf", MATCHED), "reprocess", MATCHED, init="data")
    first = est.states.iloc[0]
    p_ws = flight.pose[["px", "py", "pz"]].to_numpy()[0]
    q = flight.imu[["qx", "qy", "qz", "qw"]].to_numpy()[0]
    from estwork.conventions import rotate_batch

    np.testing.assert_allclose(
        first[["px", "py", "pz"]].to_numpy(), p_ws - rotate_batch(q, np.array(SPEC.p_bs_m))
    )
    assert np.allclose(first[["vx", "vy", "vz"]].to_numpy(), 0.0)


def test_a_diverging_filter_stops_with_step_stamp_and_name_and_keeps_its_estimates(flight: Log) -> None:
    f = exploding_filter()  # explodes within a few dozen steps
    tuning = replace(Tuning(), initial=InitialTuning(x0=(1.0,) * 6, p0_var=(1.0,) * 6))
    with pytest.raises(DivergenceError, match=r"'exploder'.*not finite at t_ns \d+.*step \d+ of") as info:
        replay(flight, f, "naive", tuning)
    kept = info.value.estimates.states
    assert 10 < len(kept) < len(flight.imu)
    assert np.isfinite(kept["var_px"].to_numpy()).all()


def test_the_shipped_figure8_dataset_needs_delay_compensation() -> None:
    from importlib.resources import files
    from pathlib import Path

    from estwork.filters import load_tuning
    from estwork.io import load

    bag = Path(__file__).resolve().parents[2] / "datasets" / "figure8.bag"
    log = load(bag, cache=False)
    assert log.meta.p_bs == pytest.approx((0.03, -0.07, 0.1))  # from /pose/extrinsic
    tuning = load_tuning(Path(str(files("estwork") / "filters" / "tunings" / "euroc_c3_sim.toml")))
    tuning = replace(tuning, lever_arm_m=log.meta.p_bs, sensor_rotation_xyzw=log.meta.q_bs)
    rmse = {}
    for strategy in ("naive", "reprocess"):
        est = replay(log, make_filter("eskf", tuning), strategy, tuning, init="truth")
        rmse[strategy] = metrics(est, log.truth)
    assert rmse["reprocess"]["position_rmse_m"] < 0.02
    assert rmse["reprocess"]["position_rmse_m"] < 0.3 * rmse["naive"]["position_rmse_m"]
    assert rmse["reprocess"]["nees_in_band_fraction"] > 0.85
