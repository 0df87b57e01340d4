"""``arrival_order`` is the engine's sort of events: by arrival, IMU first on ties, then by stamp."""

from __future__ import annotations

import numpy as np
import pytest

from estwork.replay.inputs import EVENT_IMU, EVENT_MEASUREMENT, arrival_order


def _lexsorted(
    t_imu: np.ndarray, recv_imu: np.ndarray, t_meas: np.ndarray, recv_meas: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    n, m = len(t_imu), len(t_meas)
    recv = np.concatenate([recv_imu, recv_meas])
    kind = np.concatenate([np.full(n, EVENT_IMU), np.full(m, EVENT_MEASUREMENT)]).astype(np.int64)
    stamp = np.concatenate([t_imu, t_meas])
    index = np.concatenate([np.arange(n), np.arange(m)]).astype(np.int64)
    order = np.lexsort((stamp, kind, recv))
    return kind[order], index[order]


@pytest.mark.parametrize("imu_in_order", [True, False])
def test_arrival_order_equals_a_lexicographic_sort(imu_in_order: bool) -> None:
    rng = np.random.default_rng(4)
    for _ in range(200):
        n, m = int(rng.integers(0, 50)), int(rng.integers(0, 25))
        t_imu = np.cumsum(rng.integers(1, 4, n)).astype(np.int64)
        recv_imu = t_imu + rng.integers(0, 4, n)
        if imu_in_order:
            recv_imu = np.maximum.accumulate(recv_imu)  # arrivals that never go back, ties included
        t_meas = rng.integers(0, 80, m).astype(np.int64)
        recv_meas = t_meas + rng.integers(0, 15, m)
        if m > 2:
            t_meas[1], recv_meas[1] = t_meas[0], recv_meas[0]  # two measurements alike
        got = arrival_order(t_imu, recv_imu.astype(np.int64), t_meas, recv_meas.astype(np.int64))
        want = _lexsorted(t_imu, recv_imu, t_meas, recv_meas)
        np.testing.assert_array_equal(got[0], want[0])
        np.testing.assert_array_equal(got[1], want[1])
