"""Truth association: linear position and velocity, slerped attitude, span and gaps."""

from __future__ import annotations

import numpy as np
import pandas as pd

from estwork.conventions import quat_exp_batch
from estwork.io.truth import associate_pv, associate_truth


def _truth(t_ns: np.ndarray) -> pd.DataFrame:
    n = len(t_ns)
    q = quat_exp_batch(np.column_stack([np.zeros(n), np.zeros(n), np.linspace(0.0, 1.0, n)]))
    return pd.DataFrame(
        {
            "px": np.arange(n, dtype=float),
            "py": 0.0,
            "pz": 0.0,
            "vx": 2.0 * np.arange(n),
            "vy": 0.0,
            "vz": 0.0,
            "qx": q[:, 0],
            "qy": q[:, 1],
            "qz": q[:, 2],
            "qw": q[:, 3],
            "bax": 0.5,
            "bay": 0.0,
            "baz": 0.0,
        },
        index=pd.Index(t_ns, name="t_ns"),
    )


def test_truth_is_interpolated_inside_its_span_and_masked_outside() -> None:
    truth = _truth(np.array([0, 10, 20, 30], dtype=np.int64) * 1_000_000)
    t = np.array([-5, 5, 15, 30, 35], dtype=np.int64) * 1_000_000
    tr = associate_truth(truth, t)
    assert tr.mask.tolist() == [False, True, True, True, False]
    np.testing.assert_allclose(tr.p_wb[:, 0], [0.5, 1.5, 3.0])
    np.testing.assert_allclose(tr.v_wb[:, 0], [1.0, 3.0, 6.0])
    yaw = 2 * np.arctan2(tr.q_wb[:, 2], tr.q_wb[:, 3])  # slerp about z: the angle is linear
    np.testing.assert_allclose(yaw, [1 / 6, 1 / 2, 1.0], atol=1e-12)
    assert tr.b_a is not None and tr.b_g is None
    np.testing.assert_allclose(tr.b_a[:, 0], 0.5)


def test_stamps_inside_a_long_truth_gap_get_no_truth() -> None:
    truth = _truth(np.array([0, 10, 20, 500, 510], dtype=np.int64) * 1_000_000)
    t = np.array([0, 5, 20, 100, 400, 500, 505], dtype=np.int64) * 1_000_000
    assert associate_truth(truth, t).mask.all()
    gapped = associate_truth(truth, t, max_gap_ns=50_000_000)
    assert gapped.mask.tolist() == [True, True, True, False, False, True, True]
    assert len(gapped.p_wb) == 5


def test_a_few_stamps_get_what_the_same_stamps_get_among_all() -> None:
    rng = np.random.default_rng(2)
    t_truth = np.cumsum(rng.integers(5, 15, 400)).astype(np.int64) * 1_000_000
    truth = _truth(t_truth)
    t_all = np.sort(rng.integers(t_truth[0] - 20_000_000, t_truth[-1] + 20_000_000, 300)).astype(np.int64)
    every = associate_truth(truth, np.concatenate([t_truth[:1], t_all, t_truth[-1:]]))
    rows = np.flatnonzero(every.mask[1:-1])  # rows of t_all in the full answer, shifted by the first stamp
    for k in (0, 7, len(rows) // 2, len(rows) - 1):
        few = associate_truth(truth, t_all[rows[k] : rows[k] + 1])
        assert few.mask.tolist() == [True]
        for name in ("p_wb", "v_wb", "q_wb", "b_a"):
            np.testing.assert_array_equal(getattr(few, name)[0], getattr(every, name)[k + 1], err_msg=name)


def test_associate_pv_gives_associate_truths_positions_and_velocities() -> None:
    rng = np.random.default_rng(3)
    t_truth = np.cumsum(rng.integers(5, 15, 200)).astype(np.int64) * 1_000_000
    truth = _truth(t_truth)
    t = np.sort(rng.integers(t_truth[0] - 50_000_000, t_truth[-1] + 50_000_000, 500)).astype(np.int64)
    tr = associate_truth(truth, t)
    mask, pv = associate_pv(truth, t)
    assert not mask.all() and mask.any()
    np.testing.assert_array_equal(mask, tr.mask)
    np.testing.assert_array_equal(pv, np.hstack([tr.p_wb, tr.v_wb]))
