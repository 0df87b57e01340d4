"""The tune scores reprocess on the log with its measurements on time: the same likelihood, no reruns."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from estwork.eval.likelihood import innovation_loglik
from estwork.filters.tuning import MeasurementTuning, ProcessTuning, SensorTuning, Tuning
from estwork.io import Log
from estwork.io.log import PoseStream
from estwork.replay import replay
from estwork.sim.kinematic import SyntheticSpec, synthetic_log
from estwork.tune import Objective, TuneLog
from estwork.tune.stamp_order import on_time_log

NAMES = ("accel_noise", "position_std")


@pytest.fixture(scope="module")
def late_log() -> Log:
    """10 s, 200 Hz IMU, 20 Hz poses 0.1 s late plus up to 40 ms of random latency (in order)."""
    log = synthetic_log(SyntheticSpec(duration_s=10.0, pose_delay_s=0.1), seed=11)
    rng = np.random.default_rng(5)
    pose = log.pose.copy()
    pose["t_recv_ns"] = pose["t_recv_ns"].to_numpy() + rng.integers(0, 40_000_000, len(pose))
    return replace(log, pose=pose)


def _overtaking(log: Log) -> Log:
    pose = log.pose.copy()
    recv = pose["t_recv_ns"].to_numpy().copy()
    recv[10] = recv[11] + 1_000_000  # the 11th measurement arrives after the 12th
    pose["t_recv_ns"] = recv
    return replace(log, pose=pose)


def _tuning(log: Log) -> Tuning:
    return Tuning(
        process=ProcessTuning(
            accel_noise_density_mps2_per_rthz=0.01, gyro_noise_density_radps_per_rthz=0.002
        ),
        measurement=MeasurementTuning(position_std_m=0.01, use_message_covariance=False),
        lever_arm_m=log.meta.p_bs or (),
    )


@pytest.mark.parametrize("filter_name", ["ekf", "eskf"])
def test_reprocess_is_scored_on_time_with_the_likelihood_of_the_late_replay(
    late_log: Log, filter_name: str
) -> None:
    tuning = _tuning(late_log)
    obj = Objective([TuneLog("late", late_log, tuning)], filter_name, "reprocess", NAMES, init="truth")
    scored = obj.scored_logs[0].log
    assert (scored.pose["t_recv_ns"].to_numpy() == scored.pose.index.to_numpy()).all()
    assert late_log.pose["t_recv_ns"].to_numpy().max() > late_log.pose.index.to_numpy().max()  # input kept
    theta = np.log([0.02, 0.005])
    late = replay(late_log, filter_name, "reprocess", obj.tuning_for(obj.logs[0], theta), init="truth")
    assert late.stats["reprocessed_steps"] > 0
    on_time = replay(scored, filter_name, "reprocess", obj.tuning_for(obj.logs[0], theta), init="truth")
    assert on_time.stats["reprocessed_steps"] == 0
    assert obj(theta) == -innovation_loglik(late.innovations)  # bit for bit on the filterpy path
    # the summary's replays keep the log as recorded (online states are those of the late arrivals)
    assert obj.run(obj.logs[0], theta).stats["reprocessed_steps"] == late.stats["reprocessed_steps"]


def test_measurements_that_overtake_keep_the_log_and_its_likelihood(late_log: Log) -> None:
    log = _overtaking(late_log)
    assert on_time_log(log, _tuning(log), "reprocess", None) is log
    obj = Objective([TuneLog("late", log, _tuning(log))], "ekf", "reprocess", NAMES, init="truth")
    theta = np.log([0.02, 0.005])
    late = replay(log, "ekf", "reprocess", obj.tuning_for(obj.logs[0], theta), init="truth")
    assert obj(theta) == -innovation_loglik(late.innovations)


def test_strategies_that_depend_on_arrival_keep_the_log(late_log: Log) -> None:
    for name in ("naive", "drop", "larsen", "retrodict", "horizon"):
        assert on_time_log(late_log, _tuning(late_log), name, None) is late_log


def test_a_delay_beyond_the_horizon_keeps_the_log(late_log: Log) -> None:
    assert (
        on_time_log(late_log, _tuning(late_log), "reprocess", {"horizon_s": 0.12}) is late_log
    )  # delays 0.10–0.14 s
    assert on_time_log(late_log, _tuning(late_log), "reprocess", {"horizon_s": 0.3}) is not late_log


def test_one_stamp_on_two_sensors_keeps_the_log(late_log: Log) -> None:
    twin = PoseStream("/mocap", late_log.pose.iloc[::3].copy())  # shares stamps with the first sensor
    log = replace(late_log, extra_poses=(twin,))
    assert on_time_log(log, _tuning(log), "reprocess", None) is log
    shifted = twin.frame.copy()
    shifted.index = shifted.index + 1_000_000  # 1 ms later, and so its arrivals: all distinct
    shifted["t_recv_ns"] = shifted["t_recv_ns"] + 1_000_000
    two = replace(late_log, extra_poses=(replace(twin, frame=shifted),))
    on_time = on_time_log(two, _tuning(two), "reprocess", None)
    assert all((s.frame["t_recv_ns"] == s.frame.index).all() for s in on_time.pose_streams)


def _compare(log: Log, tuning: Tuning, options: dict[str, float]) -> tuple[bool, float, float]:
    """Whether the log is scored on time, and the reprocess likelihoods of it as recorded and as scored."""
    scored = on_time_log(log, tuning, "reprocess", options)
    late = replay(log, "ekf", "reprocess", tuning, init="truth", strategy_options=options)
    used = replay(scored, "ekf", "reprocess", tuning, init="truth", strategy_options=options)
    return scored is not log, innovation_loglik(late.innovations), innovation_loglik(used.innovations)


def test_imu_delivered_before_its_stamps_counts_against_the_horizon(late_log: Log) -> None:
    """The filter runs at its newest IMU stamp: IMU arriving 50 ms early makes poses 0.1 s late
    at arrival 0.15 s behind it, beyond a 0.12 s horizon (too late as recorded, not on time)."""
    imu = late_log.imu.copy()
    imu["t_recv_ns"] = imu.index.to_numpy() - 50_000_000
    log = replace(late_log, imu=imu)
    converted, as_recorded, scored = _compare(log, _tuning(log), {"horizon_s": 0.2})
    assert converted and scored == as_recorded
    converted, as_recorded, scored = _compare(log, _tuning(log), {"horizon_s": 0.12})
    assert not converted and scored == as_recorded


def test_a_sensor_stamp_offset_is_part_of_the_delay(late_log: Log) -> None:
    topic = late_log.meta.pose_topic
    tuning = replace(_tuning(late_log), sensors=(SensorTuning(topic=topic, time_offset_s=-0.05),))
    converted, as_recorded, scored = _compare(late_log, tuning, {"horizon_s": 0.12})
    assert not converted and scored == as_recorded  # 0.15–0.19 s behind: beyond the horizon
    converted, as_recorded, scored = _compare(late_log, tuning, {"horizon_s": 0.3})
    assert converted and scored == as_recorded
