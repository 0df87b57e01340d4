"""The end of a log: measurements stamped after the last IMU sample are counted the same by
every strategy, ``horizon`` fuses what it held back, and a pose sensor that gave nothing is named."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from estwork.errors import DataWarning
from estwork.filters import Tuning
from estwork.io import Log
from estwork.io.log import PoseStream, with_pose_streams
from estwork.replay import replay
from estwork.sim.kinematic import SyntheticSpec, synthetic_log

TUNING = Tuning(lever_arm_m=(0.03, -0.07, 0.1))
FULL = synthetic_log(SyntheticSpec(duration_s=4.0, pose_rate_hz=20.0), seed=5)  # poses 0.1 s late
CUT_NS = int(FULL.imu.index[0]) + 3_500_000_000
LOG = Log(FULL.imu[FULL.imu.index <= CUT_NS], FULL.pose, FULL.truth, FULL.meta)
"""The IMU ends at 3.5 s; the poses go on to 4 s (their messages arrive after the last IMU sample)."""
T_LAST_NS = int(LOG.imu.index[-1])
AHEAD = int((LOG.pose.index > T_LAST_NS).sum())


CASES = [("reprocess", "filterpy"), ("reprocess", "fast"), ("horizon", "filterpy"), ("larsen", "filterpy")]


@pytest.mark.parametrize(("strategy", "backend"), [*CASES, ("retrodict", "filterpy")])
def test_measurements_stamped_after_the_last_imu_sample_are_after_the_end_for_every_strategy(
    strategy: str, backend: str
) -> None:
    assert AHEAD == 9  # stamped 3.55 … 3.95 s
    s = replay(LOG, "ekf", strategy, TUNING, init="truth", backend=backend).stats
    assert s.updates_after_end == AHEAD
    assert s.updates_too_late == 0
    assert s.updates_applied + s.updates_gated == len(LOG.pose) - AHEAD


def test_horizon_fuses_what_it_held_back_and_reaches_the_last_imu_sample() -> None:
    ref = replay(LOG, "ekf", "reprocess", TUNING, init="truth")
    est = replay(LOG, "ekf", "horizon", TUNING, init="truth", strategy_options={"delay_s": 0.15})
    assert est.filtered is not None and ref.filtered is not None
    assert est.filtered.index[-1] == ref.filtered.index[-1] == T_LAST_NS
    assert list(est.filtered.index) == list(ref.filtered.index)  # the initial state's row included
    np.testing.assert_allclose(est.filtered.iloc[0].to_numpy(), ref.filtered.iloc[0].to_numpy(), atol=1e-12)
    tail = ref.filtered.index[ref.filtered.index > T_LAST_NS - 300_000_000]  # what the horizon held back
    np.testing.assert_allclose(
        est.filtered.loc[tail].to_numpy(), ref.filtered.loc[tail].to_numpy(), atol=1e-9
    )
    assert est.stats.updates_applied == ref.stats.updates_applied
    assert len(est.innovations) == len(ref.innovations)


def _second_sensor(log: Log, frame: pd.DataFrame) -> Log:
    stream = PoseStream("/gnss", frame, "geometry_msgs/msg/PointStamped", (0.0, 0.0, 0.0), None, 0.0)
    return with_pose_streams(log, [stream])


def test_a_pose_sensor_that_gives_no_update_is_named() -> None:
    late = FULL.pose[["px", "py", "pz"]].iloc[10:70:4].copy()  # 0.5 … 3.3 s
    late["t_recv_ns"] = late.index.to_numpy() + 400_000_000  # 0.4 s late: past a 0.2 s horizon
    two = _second_sensor(FULL, late)
    with pytest.warns(
        DataWarning, match=r"pose sensor '/gnss' \(--pose-topic 2\) gave no update: none of its 15"
    ):
        est = replay(two, "ekf", "reprocess", TUNING, init="truth", strategy_options={"horizon_s": 0.2})
    assert est.stats.updates_too_late == len(late)
    assert est.stats.updates_applied > 0


def test_a_pose_sensor_without_messages_is_named() -> None:
    empty = FULL.pose[["px", "py", "pz", "t_recv_ns"]].iloc[:0]
    with pytest.warns(DataWarning, match=r"pose sensor '/gnss' \(--pose-topic 2\) has no messages"):
        replay(_second_sensor(FULL, empty), "ekf", "reprocess", TUNING, init="truth")


def test_one_sensor_that_is_fused_gives_no_such_warning(recwarn: pytest.WarningsRecorder) -> None:
    half = FULL.pose[["px", "py", "pz", "t_recv_ns"]].iloc[::2]
    replay(_second_sensor(FULL, half), "ekf", "reprocess", dataclasses.replace(TUNING), init="truth")
    assert not [w for w in recwarn if "pose sensor" in str(w.message)]


def test_a_batched_pass_counts_them_as_a_single_replay_does() -> None:
    from estwork.fast.sweep import replay_batch

    wider = dataclasses.replace(
        TUNING, measurement=dataclasses.replace(TUNING.measurement, position_std_m=0.02)
    )
    for est in replay_batch(LOG, "ekf", "reprocess", [TUNING, wider], init="truth"):
        assert est is not None and est.stats.updates_after_end == AHEAD
