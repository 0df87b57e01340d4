"""Closed-loop flights: the attitude loop on the IMU, the position loop on truth or an estimator."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from estwork.control.gain_files import load_gains
from estwork.filters.base import Estimate, ImuSample, Measurement
from estwork.filters.registry import make_filter
from estwork.filters.tuning import InitialTuning, load_tuning
from estwork.replay.engine import replay
from estwork.replay.live import LiveEstimator
from estwork.sim import load_scenario
from estwork.sim.closed_loop import disturbance_onset_s, fly, limit_times


class _Recorder:
    """An estimator that reports the initial hover and records what it is fed."""

    def __init__(self) -> None:
        self.imu: list[ImuSample] = []
        self.poses: list[Measurement] = []

    def push_imu(self, sample: ImuSample) -> None:
        self.imu.append(sample)

    def push_measurement(self, z: Measurement) -> None:
        assert z.t_recv_ns <= self.imu[-1].t_ns  # delivered on arrival, never early
        self.poses.append(z)

    def estimate(self) -> Estimate:
        return Estimate(self.imu[-1].t_ns, np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]), np.eye(6))


def test_the_loop_is_fed_exactly_the_flights_recorded_log() -> None:
    sc = replace(load_scenario("t3_1_hover"), duration_s=3.0)
    rec = _Recorder()
    r = fly(sc, load_gains("seed"), estimator=rec, window_start_s=0.0)
    imu, pose = r.sim.log.imu, r.sim.log.pose
    assert [s.t_ns for s in rec.imu] == list(imu.index)
    np.testing.assert_allclose(np.array([s.omega_b for s in rec.imu]), imu[["wx", "wy", "wz"]], atol=1e-12)
    np.testing.assert_allclose(np.array([s.f_b for s in rec.imu]), imu[["ax", "ay", "az"]], atol=1e-12)
    q_rec = np.array([s.q_wb for s in rec.imu])
    np.testing.assert_allclose(q_rec, imu[["qx", "qy", "qz", "qw"]], atol=1e-12)
    np.testing.assert_allclose(r.attitude[["qx", "qy", "qz", "qw"]], q_rec, atol=0)  # seed: raw AHRS
    delivered = pose[pose["t_recv_ns"] <= imu.index[-1]]
    assert [z.t_ns for z in rec.poses] == list(delivered.index)
    assert [z.t_recv_ns for z in rec.poses] == list(delivered["t_recv_ns"])
    np.testing.assert_allclose(
        np.array([z.p_ws for z in rec.poses]), delivered[["px", "py", "pz"]], atol=1e-12
    )


def test_hover_on_truth_with_the_attitude_loop_on_the_imu_beats_the_seed() -> None:
    sc = replace(load_scenario("t3_1_hover"), duration_s=25.0)
    s = fly(sc, load_gains("t3_1_hover")).scores
    assert s is not None
    assert s.position_rms_m < 0.01
    assert s.angular_velocity_rms_radps < 0.014
    assert s.settling_time_s is None
    assert disturbance_onset_s(load_scenario("t3_3_gust")) == 40.0


@pytest.mark.parametrize("stamp_jitter_s", [0.0, 0.5])  # 0.5 s: a hover's cm/s count
def test_estimator_in_the_loop_equals_a_replay_of_the_flights_log(stamp_jitter_s: float) -> None:
    sc = replace(load_scenario("t3_1_hover"), duration_s=6.0)
    x0 = (*sc.initial_position_m, 0.0, 0.0, 0.0, *sc.imu.accel_offset_mps2)
    base = load_tuning(_c3_tuning()).with_lever_arm(sc.pose.p_bs_m)
    tuning = replace(
        base,
        initial=InitialTuning(x0=x0, p0_var=(1e-4,) * 3 + (1e-4,) * 3 + (1e-2,) * 3),
        measurement=replace(base.measurement, stamp_jitter_s=stamp_jitter_s),
    )
    est = LiveEstimator(
        make_filter("ekf", tuning),
        "reprocess",
        np.array(x0),
        np.diag(tuning.initial.p0_var),
        stamp_jitter_s=stamp_jitter_s,
    )
    r = fly(sc, load_gains("t3_1_hover"), estimator=est, window_start_s=0.0)
    assert r.estimates is not None
    ref = replay(r.sim.log, make_filter("ekf", tuning), "reprocess", tuning)
    got = r.estimates[["px", "py", "pz", "vx", "vy", "vz"]].to_numpy()
    want = ref.states.loc[r.estimates.index, ["px", "py", "pz", "vx", "vy", "vz"]].to_numpy()
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    assert ref.stats["updates_applied"] > 40
    if stamp_jitter_s > 0:  # the jitter changed the estimates (the live path did not ignore it)
        plain = replay(
            r.sim.log, make_filter("ekf", base), "reprocess", replace(tuning, measurement=base.measurement)
        )
        moved = plain.states.loc[r.estimates.index, ["px", "py", "pz"]].to_numpy()
        assert np.max(np.abs(moved - want[:, :3])) > 1e-5
    assert r.scores is not None and r.scores.position_rms_m < 0.05


def _c3_tuning() -> str:
    from importlib.resources import files

    return str(files("estwork") / "filters" / "tunings" / "euroc_c3_sim.toml")


@pytest.mark.parametrize("name", ["t3_2_wind"])
def test_scores_equal_a_recomputation_from_the_flight(name: str) -> None:
    from estwork.control.scores import contest_scores

    sc = replace(load_scenario(name), duration_s=44.0)
    r = fly(sc, load_gains(name))
    f = r.sim.flight
    again = contest_scores(
        f.index.to_numpy(),
        f[["px", "py", "pz"]].to_numpy(),
        f[["ref_px", "ref_py", "ref_pz"]].to_numpy(),
        f[["wx", "wy", "wz"]].to_numpy(),
        disturbance_onset_s=40.0,
    )
    assert again == r.scores
    assert r.scores.settling_time_s is not None


def test_the_time_at_the_limits_counts_the_samples_there() -> None:
    t_s = np.arange(6) * 0.01
    tilt = np.array([[np.nan, np.nan], [0.1, 0.5], [-0.5, 0.0], [0.2, 0.2], [0.0, -0.5], [0.0, 0.0]])
    rotors = np.full((6, 6), 500.0)
    rotors[3:5, 2] = 838.0
    limits = limit_times(t_s, tilt, rotors, 0.5, 838.0)
    assert limits.tilt_s == pytest.approx(0.03) and limits.tilt_from_s == pytest.approx(0.01)
    assert limits.rotor_speed_s == pytest.approx(0.02) and limits.rotor_speed_from_s == pytest.approx(0.03)
    none = limit_times(t_s, tilt * 0.0, rotors * 0.0, 0.5, 838.0)
    assert none.as_dict() == {
        "tilt_limit_s": 0.0,
        "tilt_limit_from_s": None,
        "rotor_speed_limit_s": 0.0,
        "rotor_speed_limit_from_s": None,
    }
