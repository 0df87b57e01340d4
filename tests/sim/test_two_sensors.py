"""The ``two_sensors`` scenario: a second, position-only sensor on its own topic, rate, delay and mount."""

from __future__ import annotations

import dataclasses

import numpy as np

from estwork.sim import load_scenario, simulate


def test_the_two_sensor_scenario_adds_a_late_position_sensor_and_keeps_the_first() -> None:
    sc = dataclasses.replace(load_scenario("two_sensors"), duration_s=2.0)
    log = simulate(sc).log
    assert [s.topic for s in log.pose_streams] == ["/pose", "/gnss"]
    gnss = log.extra_poses[0]
    assert not gnss.has_orientation and gnss.msgtype.endswith("PointStamped")
    assert gnss.p_bs == (-0.1, 0.05, 0.2)
    np.testing.assert_array_equal(gnss.frame["t_recv_ns"] - gnss.frame.index.to_numpy(), 250_000_000)
    np.testing.assert_array_equal(np.diff(gnss.frame.index.to_numpy()), 200_000_000)
    np.testing.assert_array_equal(log.pose["t_recv_ns"] - log.pose.index.to_numpy(), 30_000_000)
    # the second sensor has a generator of its own: the first sensor's samples are unchanged
    alone = simulate(dataclasses.replace(sc, extra_poses=())).log
    np.testing.assert_array_equal(alone.pose.to_numpy(), log.pose.to_numpy())
    assert alone.extra_poses == ()
