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
