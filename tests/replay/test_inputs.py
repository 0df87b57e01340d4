"""The replay inputs are the log's own IMU arrays, and give the log's values per sample and as rows."""

from __future__ import annotations

import numpy as np

from estwork.replay.inputs import prepare_inputs
from estwork.sim.kinematic import SyntheticSpec, synthetic_log

LOG = synthetic_log(SyntheticSpec(duration_s=1.0))
VECTORS = {"omega_b": ("wx", "wy", "wz"), "f_b": ("ax", "ay", "az"), "q_wb": ("qx", "qy", "qz", "qw")}


def test_replay_inputs_hold_the_logs_imu_columns_without_copying_them() -> None:
    inputs = prepare_inputs(LOG)
    imu = LOG.imu
    for field, names in VECTORS.items():
        columns = getattr(inputs, field)
        assert columns is not None
        assert len(columns) == len(names)
        for column, name in zip(columns, names, strict=True):
            assert np.shares_memory(column, imu[name].to_numpy())
            np.testing.assert_array_equal(column, imu[name].to_numpy())
    assert np.shares_memory(inputs.imu_t_ns, imu.index.to_numpy())
    assert np.shares_memory(inputs.imu_t_recv_ns, imu["t_recv_ns"].to_numpy())


def test_imu_samples_and_rows_carry_the_logs_values() -> None:
    inputs = prepare_inputs(LOG)
    imu = LOG.imu
    rows = inputs.imu_rows()
    for k in (0, 17, len(imu) - 1):
        sample = inputs.imu_sample(k)
        assert sample.t_ns == int(imu.index[k])
        np.testing.assert_array_equal(sample.omega_b, imu[["wx", "wy", "wz"]].to_numpy()[k])
        np.testing.assert_array_equal(sample.f_b, imu[["ax", "ay", "az"]].to_numpy()[k])
        assert sample.q_wb is not None
        np.testing.assert_array_equal(sample.q_wb, imu[["qx", "qy", "qz", "qw"]].to_numpy()[k])
    for got, names in zip(rows, VECTORS.values(), strict=True):
        assert got is not None
        assert got.flags.c_contiguous
        np.testing.assert_array_equal(got, imu[list(names)].to_numpy())
