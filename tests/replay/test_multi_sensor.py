"""Several pose sensors in one log: each measurement with its sensor's lever arm and noise,
interleaved late arrivals through every strategy, reprocess exact with two sensors."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from estwork.errors import DataError, FilterError
from estwork.filters import Tuning, make_filter, names
from estwork.filters.base import Measurement, SensorModel
from estwork.filters.tuning import MeasurementTuning, SensorTuning
from estwork.io import Log, save
from estwork.io.log import PoseStream, with_pose_streams
from estwork.io.multi import load_sensors
from estwork.oosm import strategy_names
from estwork.replay import replay
from estwork.replay.backends import ReplayJob, auto_backend
from estwork.replay.inputs import prepare_inputs
from estwork.replay.sensors import sensor_models
from estwork.sim.kinematic import SyntheticSpec, pose_stream_from_truth, synthetic_log
from estwork.sim.params import PoseSensorParams

P_BS_A = (0.03, -0.07, 0.1)
P_BS_B = (-0.4, 0.3, 0.5)
GNSS = PoseSensorParams(
    rate_hz=5.0, delay_s=0.25, position_std_m=0.05, p_bs_m=P_BS_B, rpy_bs_rad=(0.0, 0.0, 0.0), topic="/gnss"
)
TUNING = Tuning(
    lever_arm_m=P_BS_A,
    measurement=MeasurementTuning(position_std_m=0.01, use_message_covariance=False),
    sensors=(SensorTuning("/gnss", lever_arm_m=P_BS_B, position_std_m=0.05),),
)


def _two_sensors(duration_s: float = 4.0, *, position_only: bool = True, seed: int = 9) -> Log:
    """A 20 Hz pose 30 ms late (/pose) and a 5 Hz sensor 250 ms late (/gnss) on another mount."""
    base = synthetic_log(
        SyntheticSpec(duration_s=duration_s, pose_rate_hz=20.0, pose_delay_s=0.03), seed=seed
    )
    assert base.truth is not None
    gnss = dataclasses.replace(GNSS, position_only=position_only)
    return with_pose_streams(base, [pose_stream_from_truth(base.truth, gnss, seed=seed + 1)])


def _restamped(stream: PoseStream, t_ns: np.ndarray, recv_ns: np.ndarray) -> PoseStream:
    frame = stream.frame.copy()
    frame.index = pd.Index(t_ns, name="t_ns")
    frame["t_recv_ns"] = recv_ns
    return dataclasses.replace(stream, frame=frame)


def _shuffled(log: Log, seed: int = 0) -> Log:
    """Both sensors stamped off the IMU grid (no two stamps equal) and arriving 20 to 400 ms
    late, in random order, overtaking each other."""
    rng = np.random.default_rng(seed)
    streams = []
    for s in log.pose_streams:
        t = s.frame.index.to_numpy() + rng.integers(0, 5_000_000, len(s.frame))
        streams.append(_restamped(s, t, t + rng.integers(20_000_000, 400_000_000, len(t))))
    out = dataclasses.replace(log, pose=streams[0].frame, extra_poses=())
    return with_pose_streams(out, streams[1:])


def _on_time(log: Log) -> Log:
    first, *rest = log.pose_streams
    streams = [_restamped(s, s.frame.index.to_numpy(), s.frame.index.to_numpy()) for s in (first, *rest)]
    return with_pose_streams(dataclasses.replace(log, pose=streams[0].frame, extra_poses=()), streams[1:])


TWO = _two_sensors()


def test_a_second_pose_stream_is_carried_beside_the_first() -> None:
    assert [s.topic for s in TWO.pose_streams] == ["/pose", "/gnss"]
    assert list(TWO.poses) == ["/pose", "/gnss"]
    assert TWO.pose is TWO.pose_streams[0].frame  # log.pose stays the first sensor
    assert not TWO.extra_poses[0].has_orientation
    delay = TWO.extra_poses[0].frame["t_recv_ns"].to_numpy() - TWO.extra_poses[0].frame.index.to_numpy()
    np.testing.assert_array_equal(delay, 250_000_000)
    with pytest.raises(DataError, match="already a sensor"):
        with_pose_streams(TWO, [TWO.extra_poses[0]])


def test_inputs_interleave_both_sensors_with_their_models() -> None:
    models = sensor_models(TWO, TUNING)
    inputs = prepare_inputs(TWO, 0, models)
    assert inputs.n_meas == len(TWO.pose) + len(TWO.extra_poses[0].frame)
    assert inputs.meas_sensor is not None and set(inputs.meas_sensor.tolist()) == {0, 1}
    j_a = int(np.flatnonzero(inputs.meas_sensor == 0)[0])
    j_b = int(np.flatnonzero(inputs.meas_sensor == 1)[0])
    z_a, z_b = inputs.measurement(j_a), inputs.measurement(j_b)
    assert z_a.sensor is models[0] and z_b.sensor is models[1]
    assert z_a.q_ws is not None and z_b.q_ws is None  # /gnss is position only
    np.testing.assert_allclose(models[0].p_bs, P_BS_A)
    np.testing.assert_allclose(models[1].p_bs, P_BS_B)
    assert (models[0].position_std_m, models[1].position_std_m) == (0.01, 0.05)
    # one sensor and no [[sensors]] table: the path as before, the tuning is the model
    single = prepare_inputs(synthetic_log(SyntheticSpec(duration_s=1.0)), 0)
    assert single.sensors == () and single.measurement(0).sensor is None


def test_all_measurements_at_once_are_each_measurement_of_both_sensors() -> None:
    inputs = prepare_inputs(TWO, 0, sensor_models(TWO, TUNING))
    inputs = dataclasses.replace(inputs, meas_stamp_var=np.arange(3.0 * inputs.n_meas).reshape(-1, 3))
    every = inputs.measurements()
    assert len(every) == inputs.n_meas
    for j, z in enumerate(every):
        one = inputs.measurement(j)
        assert (z.t_ns, z.t_recv_ns, z.sensor) == (one.t_ns, one.t_recv_ns, one.sensor)
        assert type(z.t_ns) is int and type(z.t_recv_ns) is int
        pairs = ((z.p_ws, one.p_ws), (z.q_ws, one.q_ws), (z.var, one.var), (z.stamp_var, one.stamp_var))
        for got, want in pairs:
            assert (got is None) == (want is None)
            if want is not None:
                np.testing.assert_array_equal(got, want)
    assert any(z.q_ws is None for z in every) and any(z.q_ws is not None for z in every)


def test_a_second_sensor_without_a_table_takes_the_logs_extrinsic() -> None:
    models = sensor_models(TWO, Tuning(lever_arm_m=P_BS_A))
    np.testing.assert_allclose(models[1].p_bs, P_BS_B)  # from the stream's p_bs
    assert models[1].position_std_m == Tuning().measurement.position_std_m


def _model(p_bs: tuple[float, float, float], std_m: float) -> SensorModel:
    return SensorModel(1, "/b", np.array(p_bs), np.array([0.0, 0.0, 0.0, 1.0]), std_m, 0.017, False)


@pytest.mark.parametrize("name", names(), ids=names())
def test_each_measurement_is_predicted_with_its_own_sensors_lever_arm_and_noise(name: str) -> None:
    """Would fail if sensor B's measurement used A's lever arm or A's σ (or the tuning's)."""
    from estwork.conventions import quat_to_rotmat_single

    log = synthetic_log(SyntheticSpec(duration_s=1.0), seed=2)
    filt = make_filter(name, TUNING)
    replay(log, filt, "naive", TUNING, init="truth")  # leaves filt at the end of the log
    if "qw" in filt.state_names:
        R_wb = quat_to_rotmat_single(filt.estimate().x[filt.blocks["attitude"]])
    else:  # the seed family takes the attitude of the last IMU sample
        R_wb = quat_to_rotmat_single(log.imu[["qx", "qy", "qz", "qw"]].to_numpy()[-1])
    p = np.array([1.0, 2.0, 3.0])

    def z(model: SensorModel) -> Measurement:
        return Measurement(filt.t_ns, filt.t_ns, p, None, None, model)

    h_a, h_b = filt.predict_position(z(_model(P_BS_A, 0.01))), filt.predict_position(z(_model(P_BS_B, 0.01)))
    np.testing.assert_allclose(h_b - h_a, R_wb @ (np.array(P_BS_B) - np.array(P_BS_A)), atol=1e-9)
    snap = filt.snapshot()
    s_small = filt.update(z(_model(P_BS_A, 0.01))).S
    filt.restore(snap)
    s_large = filt.update(z(_model(P_BS_A, 0.05))).S
    np.testing.assert_allclose(s_large - s_small, (0.05**2 - 0.01**2) * np.eye(3), atol=1e-9)


@pytest.mark.parametrize("name", names(), ids=names())
def test_reprocess_of_two_shuffled_sensors_equals_stamp_order(name: str) -> None:
    late = _shuffled(_two_sensors(3.0))
    on_time = _on_time(late)
    options = {"horizon_s": 5.0}
    a = replay(late, make_filter(name, TUNING), "reprocess", TUNING, init="truth", strategy_options=options)
    b = replay(
        on_time, make_filter(name, TUNING), "reprocess", TUNING, init="truth", strategy_options=options
    )
    assert a.filtered is not None and b.filtered is not None
    cols = list(a.filtered.columns)
    np.testing.assert_allclose(a.filtered[cols].to_numpy(), b.filtered[cols].to_numpy(), rtol=0, atol=1e-9)
    n = sum(len(f) for f in late.poses.values())
    assert a.stats["updates_applied"] == b.stats["updates_applied"] == n
    assert a.stats["reprocessed_steps"] > 0
    assert set(a.innovations["sensor"]) == {0, 1}


@pytest.mark.parametrize("strategy", strategy_names(), ids=strategy_names())
def test_every_strategy_takes_interleaved_late_measurements_of_both_sensors(strategy: str) -> None:
    est = replay(TWO, make_filter("eskf", TUNING), strategy, TUNING, init="truth")
    inn = est.innovations
    assert est.sensor_names == ("/pose", "/gnss")
    assert np.isfinite(est.states[["px", "py", "pz"]].to_numpy()).all()
    if strategy == "drop":  # 20 ms tolerance: both sensors are later than that
        assert est.stats["updates_dropped"] > 0
        return
    assert set(inn["sensor"]) == {0, 1}
    b = inn[inn["sensor"] == 1]
    assert set(b["dim"]) == {3}  # position only
    assert (b["lag_ns"] == 250_000_000).all()
    nis_b = b["nis"].mean()
    assert 0.5 < nis_b < 10.0, nis_b  # R of /gnss (σ 5 cm) used: 3-dof NIS near 3


def test_the_wrong_noise_for_the_second_sensor_shows_in_its_nis() -> None:
    """The per-sensor NIS of metrics.json: σ 1 cm claimed for a 5 cm sensor gives NIS ≈ 75."""
    from estwork.eval import metrics

    wrong = dataclasses.replace(TUNING, sensors=(SensorTuning("/gnss", lever_arm_m=P_BS_B),))
    good = metrics(replay(TWO, "eskf", "reprocess", TUNING, init="truth"), TWO.truth)
    bad = metrics(replay(TWO, "eskf", "reprocess", wrong, init="truth"), TWO.truth)
    assert good["sensor1_topic"] == "/gnss" and good["sensor0_topic"] == "/pose"
    assert good["sensor1_updates_applied"] == len(TWO.extra_poses[0].frame)
    assert good["sensor1_nis_mean"] < 10
    assert bad["sensor1_nis_mean"] > 30
    assert abs(good["sensor0_nis_mean"] - bad["sensor0_nis_mean"]) < 0.5 * good["sensor0_nis_mean"]


def test_the_wrong_lever_arm_for_the_second_sensor_shows_in_its_innovations() -> None:
    swapped = dataclasses.replace(
        TUNING, sensors=(SensorTuning("/gnss", lever_arm_m=P_BS_A, position_std_m=0.05),)
    )
    good = replay(TWO, "eskf", "reprocess", TUNING, init="truth").innovations
    bad = replay(TWO, "eskf", "reprocess", swapped, init="truth").innovations
    assert bad[bad["sensor"] == 1]["nis"].mean() > 3 * good[good["sensor"] == 1]["nis"].mean()


def test_a_sensor_table_shifts_that_sensors_stamps() -> None:
    shifted = dataclasses.replace(
        TUNING, sensors=(SensorTuning("/gnss", lever_arm_m=P_BS_B, position_std_m=0.05, time_offset_s=0.01),)
    )
    est = replay(TWO, "eskf", "reprocess", shifted, init="truth")
    b = est.innovations[est.innovations["sensor"] == 1]
    assert (b["lag_ns"] == 240_000_000).all()
    a = est.innovations[est.innovations["sensor"] == 0]
    assert (a["lag_ns"] == 30_000_000).all()


def test_the_fast_backend_refuses_several_sensors_and_auto_falls_back() -> None:
    filt = make_filter("eskf", TUNING)
    with pytest.raises(FilterError, match="one pose sensor") as info:
        replay(TWO, filt, "reprocess", TUNING, init="truth", backend="fast")
    assert "\n" not in str(info.value)
    auto = replay(TWO, make_filter("eskf", TUNING), "reprocess", TUNING, init="truth", backend="auto")
    ref = replay(TWO, make_filter("eskf", TUNING), "reprocess", TUNING, init="truth")
    np.testing.assert_array_equal(auto.states.to_numpy(), ref.states.to_numpy())
    inputs = prepare_inputs(TWO, 0, sensor_models(TWO, TUNING))
    job = ReplayJob(inputs, make_filter("eskf", TUNING), "reprocess", ref_options(), TUNING)
    assert auto_backend(job) == "filterpy"


def ref_options() -> object:
    from estwork.oosm.registry import strategy_options

    return strategy_options("reprocess", None)


def test_a_two_sensor_bag_round_trips_and_loads_by_topic(tmp_path: object) -> None:
    from pathlib import Path

    out = save(TWO, Path(str(tmp_path)) / "two.bag", format="ros1")
    log = load_sensors(out, ["/pose", "/gnss"], cache=False)
    assert [s.topic for s in log.pose_streams] == ["/pose", "/gnss"]
    b = log.extra_poses[0]
    assert b.p_bs == pytest.approx(P_BS_B) and not b.has_orientation
    np.testing.assert_allclose(
        b.frame[["px", "py", "pz"]].to_numpy(), TWO.extra_poses[0].frame[["px", "py", "pz"]].to_numpy()
    )
    with pytest.raises(DataError, match="keeps one"):
        save(TWO, Path(str(tmp_path)) / "two_euroc", format="euroc")
    with pytest.raises(DataError, match="/gnss"):  # names the pose topics the bag has
        load_sensors(out, ["/pose", "/nope"], cache=False)
    with pytest.raises(DataError, match="per --pose-topic"):
        load_sensors(out, ["/pose", "/gnss"], pose_time_offsets_s=[0.1], cache=False)
