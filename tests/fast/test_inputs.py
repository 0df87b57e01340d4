"""The kernels read IMU vectors as columns: a log's own columns in place, rows as copies, same results."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from estwork.fast.api import run_fast, vector_columns, vector_rows
from estwork.filters import default_tuning
from estwork.io import load
from tests.fast.helpers import engine_inputs

DATASETS = Path(__file__).resolve().parents[2] / "datasets"


def test_vector_columns_take_contiguous_columns_in_place_and_copy_the_columns_of_rows() -> None:
    rows = np.random.default_rng(3).normal(size=(6, 3))
    columns = tuple(np.ascontiguousarray(rows[:, j]) for j in range(3))
    given = vector_columns(columns, 6, 3)
    assert all(np.shares_memory(g, c) for g, c in zip(given, columns, strict=True))
    assert not any(g.flags.writeable for g in given)  # the kernel is compiled for read-only inputs
    from_rows = vector_columns(rows, 6, 3)
    for j, column in enumerate(from_rows):
        assert column.flags.c_contiguous
        assert not np.shares_memory(column, rows)
        np.testing.assert_array_equal(column, rows[:, j])
    np.testing.assert_array_equal(vector_rows(columns), rows)
    np.testing.assert_array_equal(vector_rows(rows), rows)
    zeros = vector_columns(None, 6, 4)
    assert len(zeros) == 4
    assert all(z.shape == (6,) and not z.any() for z in zeros)


def test_vector_columns_refuse_the_wrong_shapes() -> None:
    rows = np.zeros((6, 3))
    with pytest.raises(ValueError, match=r"shape \(6, 4\)"):
        vector_columns(rows, 6, 4)
    with pytest.raises(ValueError, match="3 columns"):
        vector_columns((rows[:, 0], rows[:, 1]), 6, 3)
    with pytest.raises(ValueError, match="3 columns"):
        vector_columns((np.zeros(5), np.zeros(5), np.zeros(5)), 6, 3)


@pytest.mark.parametrize("filter_name", ["ekf", "eskf"])
def test_kernels_give_the_same_numbers_for_vectors_given_as_columns_or_as_rows(filter_name: str) -> None:
    log = load(DATASETS / "figure8.bag", cache=False)
    t0 = int(log.imu.index[0])
    log = replace(log, imu=log.imu[log.imu.index < t0 + 3_000_000_000])
    tuning = default_tuning(filter_name)
    inputs = engine_inputs(log, filter_name, tuning, "data")
    assert isinstance(inputs.f_b, tuple) and inputs.q_wb is not None
    assert np.shares_memory(inputs.f_b[0], log.imu["ax"].to_numpy())  # the log's column, not a copy
    q_rows = vector_rows(inputs.q_wb)
    as_rows = replace(inputs, omega_b=vector_rows(inputs.omega_b), f_b=vector_rows(inputs.f_b), q_wb=q_rows)
    a = run_fast(filter_name, "reprocess", inputs, tuning, strategy_options={"horizon_s": 0.5})
    b = run_fast(filter_name, "reprocess", as_rows, tuning, strategy_options={"horizon_s": 0.5})
    assert a.status == b.status == "ok"
    assert a.counts.updates_applied > 0
    for name in ("x", "var", "filtered_x", "innov_nu", "innov_nis"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_eskf_kernel_without_imu_orientation_equals_the_filterpy_replay() -> None:
    from estwork.replay import replay

    log = load(DATASETS / "figure8.bag", cache=False)
    t0 = int(log.imu.index[0])
    imu = log.imu[log.imu.index < t0 + 3_000_000_000].drop(columns=["qx", "qy", "qz", "qw"])
    log = replace(log, imu=imu)
    assert not log.has_orientation
    tuning = default_tuning("eskf")
    fast = replay(log, "eskf", "reprocess", tuning, init="data", backend="fast")
    ref = replay(log, "eskf", "reprocess", tuning, init="data", backend="filterpy")
    assert fast.stats.updates_applied == ref.stats.updates_applied > 0
    np.testing.assert_allclose(fast.states.to_numpy(), ref.states.to_numpy(), rtol=0, atol=1e-9)
