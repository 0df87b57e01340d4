"""The compiled kernels equal the filterpy replay (states, variances, innovations, counts) to 1e-9."""

from __future__ import annotations

from dataclasses import replace
from functools import cache
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from estwork.errors import FilterError, OosmError
from estwork.fast.api import FastInputs, has_kernel, run_fast, vector_rows
from estwork.fast.frames import to_frames
from estwork.filters import default_tuning, make_filter
from estwork.filters.tuning import GateTuning, Tuning
from estwork.io import Log, load
from estwork.replay import Estimates, replay
from tests.fast.helpers import engine_inputs

DATASETS = Path(__file__).resolve().parents[2] / "datasets"
TOL = 1e-9
SIGMA_TOL = 1e-7
"""The sigma-point filters' tolerance: their Merwe weights (α = 1e-3) are about ±1e6, so a
last-bit difference of another BLAS build grows to ~1e-9 over a thousand steps; the kernels
equal filterpy bit for bit where both link the same OpenBLAS kernels."""
FILTERS = ("ekf", "eskf", "ukf", "ukf-eskf")
WINDOWS_S: dict[str, dict[str, tuple[float, float]]] = {  # shorter where the filterpy filter is slow
    "ekf": {"figure8": (0.0, 30.0), "t3_3_gust": (30.0, 60.0)},
    "eskf": {"figure8": (0.0, 20.0), "t3_3_gust": (32.0, 52.0)},
    "ukf": {"figure8": (0.0, 15.0), "t3_3_gust": (36.0, 50.0)},
    "ukf-eskf": {"figure8": (0.0, 6.0), "t3_3_gust": (38.0, 44.0)},
}
SLICE_S = {"ekf": 20.0, "eskf": 20.0, "ukf": 12.0, "ukf-eskf": 6.0}
"""Length of the synthetic-arrival slices per filter [s]."""
OPTIONS: dict[str, dict[str, float]] = {
    "naive": {},
    "drop": {"tolerance_s": 0.05},
    "reprocess": {"horizon_s": 0.5},
}
COUNTS = (
    "imu_steps",
    "updates_applied",
    "updates_gated",
    "updates_dropped",
    "updates_too_late",
    "gate_readmissions",
    "reprocessed_steps",
)


@cache
def _dataset(name: str, window_s: tuple[float, float] | None) -> Log:
    log = load(DATASETS / f"{name}.bag", cache=False)
    return _slice(log, *window_s) if window_s is not None else log


def _slice(log: Log, from_s: float, to_s: float | None = None) -> Log:
    """The first ``from_s`` seconds of a log, or the span from ``from_s`` to ``to_s``."""
    t0 = int(log.imu.index[0])
    t_from, t_to = (
        (t0, t0 + round(from_s * 1e9)) if to_s is None else (t0 + round(from_s * 1e9), t0 + round(to_s * 1e9))
    )

    def cut(frame: pd.DataFrame) -> pd.DataFrame:
        return frame[(frame.index >= t_from) & (frame.index < t_to)]

    truth = None if log.truth is None else cut(log.truth)
    return replace(log, imu=cut(log.imu), pose=cut(log.pose), truth=truth)


def _tuning(name: str, log: Log, **changes: object) -> Tuning:
    """The filter's default tuning with the log's sensor extrinsics (as ``estwork replay`` sets them)."""
    tuning = default_tuning(name)
    if log.meta.p_bs is not None:
        tuning = tuning.with_lever_arm(log.meta.p_bs)
    if log.meta.q_bs is not None:
        tuning = replace(tuning, sensor_rotation_xyzw=tuple(log.meta.q_bs))
    return replace(tuning, **changes)  # type: ignore[arg-type]


def _assert_frames_close(fast: pd.DataFrame, ref: pd.DataFrame, what: str, tol: float = TOL) -> None:
    assert list(fast.columns) == list(ref.columns), what
    np.testing.assert_array_equal(fast.index.to_numpy(), ref.index.to_numpy(), err_msg=what)
    np.testing.assert_allclose(
        fast.to_numpy(dtype=np.float64), ref.to_numpy(dtype=np.float64), rtol=tol, atol=tol, err_msg=what
    )


def _assert_same(name: str, strategy: str, log: Log, tuning: Tuning) -> Estimates:
    options = OPTIONS[strategy]
    ref = replay(log, make_filter(name, tuning), strategy, tuning, init="truth", strategy_options=options)
    inputs = engine_inputs(log, name, tuning, "truth")
    result = run_fast(name, strategy, inputs, tuning, strategy_options=options)
    assert result.status == "ok"
    frames = to_frames(name, inputs, result)
    tol = SIGMA_TOL if name.startswith("ukf") else TOL
    _assert_frames_close(frames.states, ref.states, "states", tol)
    _assert_frames_close(frames.innovations, ref.innovations, "innovations", tol)
    if ref.filtered is None:
        assert frames.filtered is None
    else:
        assert frames.filtered is not None
        _assert_frames_close(frames.filtered, ref.filtered, "filtered", tol)
    assert {k: frames.stats[k] for k in COUNTS} == {k: ref.stats[k] for k in COUNTS}
    return ref


def _jittered(log: Log, seconds: float, seed: int) -> Log:
    """A slice whose poses arrive 0–0.7 s after capture in random order, with message variances."""
    log = _slice(log, seconds)
    rng = np.random.default_rng(seed)
    pose = log.pose.copy()
    t = pose.index.to_numpy()
    pose["t_recv_ns"] = t + rng.integers(0, 700_000_000, len(t))
    pose["var_px"] = rng.uniform(0.5e-4, 2e-4, len(t))
    pose["var_py"] = rng.uniform(0.5e-4, 2e-4, len(t))
    pose["var_pz"] = np.where(rng.random(len(t)) < 0.1, 0.0, 1e-4)  # a zero: the tuning's R instead
    return replace(log, pose=pose)


def _with_outliers(log: Log, seconds: float, seed: int) -> Log:
    """A slice with position jumps that a gate rejects, then a lasting offset that it must re-admit."""
    log = _slice(log, seconds)
    rng = np.random.default_rng(seed)
    pose = log.pose.copy()
    p = pose[["px", "py", "pz"]].to_numpy(copy=True)
    bad = rng.random(len(p)) < 0.08
    p[bad] += rng.normal(0.0, 0.5, (int(bad.sum()), 3))
    p[len(p) // 2 :, 0] += 0.3  # the sensor jumps for good: the gate locks out, then re-admits
    pose[["px", "py", "pz"]] = p
    t = pose.index.to_numpy()
    pose["t_recv_ns"] = t + rng.integers(50_000_000, 150_000_000, len(t))
    return replace(log, pose=pose)


@pytest.mark.parametrize("dataset", ["figure8", "t3_3_gust"])
@pytest.mark.parametrize("strategy", ["naive", "drop", "reprocess"])
@pytest.mark.parametrize("name", FILTERS)
def test_kernels_equal_the_filterpy_replay_on_the_datasets(name: str, strategy: str, dataset: str) -> None:
    log = _dataset(dataset, WINDOWS_S[name][dataset])  # the gust (40–42 s) inside every window
    _assert_same(name, strategy, log, _tuning(name, log))


@pytest.mark.parametrize("name", FILTERS)
@pytest.mark.parametrize("strategy", ["naive", "drop", "reprocess"])
def test_kernels_equal_the_filterpy_replay_with_shuffled_arrivals(name: str, strategy: str) -> None:
    log = _jittered(_dataset("figure8", None), SLICE_S[name], seed=7)
    tuning = _tuning(
        name, log, measurement=replace(default_tuning(name).measurement, use_message_covariance=True)
    )
    ref = _assert_same(name, strategy, log, tuning)
    if strategy == "reprocess":
        assert ref.stats["updates_too_late"] > 0  # some arrive beyond the 0.5 s horizon
        assert ref.stats["reprocessed_steps"] > 0


@pytest.mark.parametrize("name", FILTERS)
@pytest.mark.parametrize("strategy", ["naive", "reprocess"])
def test_kernels_gate_and_readmit_as_the_filterpy_replay_does(name: str, strategy: str) -> None:
    log = _with_outliers(_dataset("t3_3_gust", None), SLICE_S[name], seed=3)
    tuning = _tuning(
        name, log, gate=GateTuning(enabled=True, probability=0.999, max_rejections=4, max_gap_s=0.5)
    )
    ref = _assert_same(name, strategy, log, tuning)
    assert ref.stats["updates_gated"] > 0
    assert ref.stats["gate_readmissions"] > 0


@pytest.mark.parametrize("name", ["ekf", "eskf"])
def test_reprocess_kernels_equal_the_filterpy_replay_with_stamps_between_imu_samples(name: str) -> None:
    log = _slice(_dataset("figure8", None), 15.0)
    pose = log.pose.copy()
    t = pose.index.to_numpy()
    t = t + np.where(np.arange(len(t)) % 2 == 0, 0, 3_000_000)  # every other pose 3 ms after an IMU stamp
    pose.index = pd.Index(t, name="t_ns")
    pose["t_recv_ns"] = t + 120_000_000
    log = replace(log, pose=pose)
    assert not np.isin(log.pose.index, log.imu.index).all()
    ref = _assert_same(name, "reprocess", log, _tuning(name, log))
    assert ref.stats["reprocessed_steps"] > 0


@pytest.mark.parametrize("name", ["eskf", "ukf-eskf"])
def test_ins_kernels_take_position_only_measurements(name: str) -> None:
    log = _slice(_dataset("figure8", None), SLICE_S[name])
    log = replace(log, pose=log.pose.drop(columns=["qx", "qy", "qz", "qw"]))
    assert not log.pose_has_orientation
    _assert_same(name, "reprocess", log, _tuning(name, log))


@pytest.mark.parametrize("name", FILTERS)
def test_kernel_reports_the_step_where_the_state_stops_being_finite(name: str) -> None:
    log = _slice(_dataset("figure8", None), 5.0)
    tuning = _tuning(name, log)
    inputs = engine_inputs(log, name, tuning, "truth")
    f_b = vector_rows(inputs.f_b).copy()
    f_b[123] = np.nan
    result = run_fast(name, "naive", replace(inputs, f_b=f_b), tuning)
    assert result.status == "state_not_finite"
    assert result.fail_index == 123
    assert result.done[:123].all()
    assert not result.done[123:].any()


@pytest.mark.parametrize("name", ["ukf", "ukf-eskf"])
def test_sigma_point_kernels_stop_at_a_covariance_without_square_root(name: str) -> None:
    log = _slice(_dataset("figure8", None), 2.0)
    tuning = _tuning(name, log)
    inputs = engine_inputs(log, name, tuning, "truth")
    P0 = np.eye(inputs.P0.shape[0]) * 1e-4
    P0[2, 2] = np.nan  # neither a Cholesky factor nor a symmetric root: the first predict stops
    result = run_fast(name, "naive", replace(inputs, P0=P0), tuning)
    assert result.status in ("covariance_not_finite", "state_not_finite")
    assert result.fail_index == inputs.first + 1
    assert result.done[: inputs.first + 1].all()
    assert not result.done[inputs.first + 1 :].any()


@pytest.mark.parametrize("name", ["ukf", "ukf-eskf"])
def test_sigma_point_kernels_take_the_symmetric_root_as_filterpy_does(name: str) -> None:
    log = _slice(_dataset("figure8", None), 3.0)
    n = 9 if name == "ukf" else 15
    p0_var = tuple(0.0 if k < 3 else 1e-4 * (1 + k) for k in range(n))  # singular: no Cholesky factor
    tuning = _tuning(name, log)
    tuning = replace(tuning, initial=replace(tuning.initial, p0_var=p0_var))
    _assert_same(name, "naive", log, tuning)


def test_kernels_exist_for_the_builtin_models_only() -> None:
    assert has_kernel("ekf", "reprocess")
    assert has_kernel("eskf", "drop")
    assert has_kernel("ukf", "naive")
    assert has_kernel("ukf-eskf", "reprocess")
    assert not has_kernel("ekf-lever", "naive")
    assert not has_kernel("ekf", "larsen")


def test_kernel_refuses_what_the_python_path_refuses() -> None:
    log = _slice(_dataset("figure8", None), 2.0)
    tuning = _tuning("ekf", log)
    inputs: FastInputs = engine_inputs(log, "ekf", tuning, "truth")
    with pytest.raises(FilterError, match="orientation"):
        run_fast("ekf", "naive", replace(inputs, q_wb=None), tuning)
    with pytest.raises(FilterError, match="orientation"):
        run_fast("ukf", "naive", replace(inputs, q_wb=None), tuning)
    with pytest.raises(FilterError, match="no compiled kernel"):
        run_fast("ekf-lever", "naive", inputs, tuning)
    with pytest.raises(OosmError, match="horizon"):
        run_fast("ekf", "reprocess", inputs, tuning, strategy_options={"horizon_s": 0.0})
    with pytest.raises(TypeError, match="horizon_s"):
        run_fast("ekf", "drop", inputs, tuning, strategy_options={"horizon_s": 1.0})
