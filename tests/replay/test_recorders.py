"""The block methods of the built-in recorders store what their per-item methods store."""

from __future__ import annotations

import numpy as np
import pytest

from estwork.filters import default_tuning, make_filter
from estwork.replay.recorders import OnlineRecorder


@pytest.mark.parametrize(
    "steps",
    [
        list(range(10, 20)),  # consecutive: the usual block
        [3, 5, 4, 6],  # out of order, first and last spanning the block's length
        [2, 9, 4],  # gaps
    ],
)
def test_an_online_block_is_stored_as_its_rows_one_by_one(steps: list[int]) -> None:
    filt = make_filter("ekf", default_tuning("ekf"))
    rng = np.random.default_rng(1)
    x = rng.normal(size=(len(steps), 9))
    A = rng.normal(size=(len(steps), 9, 9))
    P = A @ A.transpose(0, 2, 1)
    t_ns = np.arange(30, dtype=np.int64) * 5_000_000
    block = OnlineRecorder(filt, t_ns, keep_pv_cov=True)
    rows = OnlineRecorder(filt, t_ns, keep_pv_cov=True)
    block.on_online_block(steps, [int(t_ns[k]) for k in steps], x, P)
    for r, k in enumerate(steps):
        rows.on_online(k, int(t_ns[k]), x[r], P[r])
    np.testing.assert_array_equal(block.x, rows.x)
    np.testing.assert_array_equal(block.var, rows.var)
    np.testing.assert_array_equal(block.done, rows.done)
    assert block.pv_cov_rows is not None and rows.pv_cov_rows is not None
    np.testing.assert_array_equal(block.pv_cov_rows, rows.pv_cov_rows)
    assert block.last == rows.last == steps[-1]


def test_a_strategy_that_overrides_online_arrays_is_asked_for_every_online_state() -> None:
    from estwork.filters.base import ImuSample
    from estwork.filters.tuning import GateTuning
    from estwork.oosm.base import NoOptions
    from estwork.oosm.gate import Gate
    from estwork.oosm.strategies import Naive
    from estwork.replay.stepper import Replayer

    class Shifted(Naive):
        """Reports every online state shifted by 1 m in x, in a buffer it rewrites."""

        def online_arrays(self) -> tuple[int, np.ndarray, np.ndarray]:
            t_ns, x, P = super().online_arrays()
            self.buffer = getattr(self, "buffer", np.empty(len(x)))
            self.buffer[:] = x
            self.buffer[0] += 1.0
            return t_ns, self.buffer, P

    filt = make_filter("ekf", default_tuning("ekf"))
    filt.initialize(np.zeros(9), np.eye(9), 0)
    strategy = Shifted(filt, Gate(GateTuning()), NoOptions())
    assert not strategy.online_arrays_fresh  # its buffer is rewritten: never kept by reference
    t_ns = np.arange(1, 6, dtype=np.int64) * 5_000_000
    online = OnlineRecorder(filt, t_ns)
    stepper = Replayer(filt, strategy, [online], check_every=4)
    q = np.array([0.0, 0.0, 0.0, 1.0])
    for k, t in enumerate(t_ns.tolist()):
        stepper.push_imu(ImuSample(t, np.zeros(3), np.array([0.0, 0.0, 9.81]), q), k)
    stepper.finish()
    np.testing.assert_allclose(online.x[:, 0], 1.0 + np.zeros(5), atol=1e-9)  # each row, not the last five
