"""``reprocess`` on the ekf carries a late correction through the stored steps: the same as a re-run."""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from estwork.conventions import quat_to_rotmat_single
from estwork.fast.api import FastResult, run_fast, vector_columns
from estwork.fast.ekf import ekf_carry_correction, ekf_predict
from estwork.fast.layout import FP_BA_STEP, FP_KIN_STEP, FP_Q_PP, FP_Q_VV, N_FP
from estwork.filters import default_tuning
from estwork.filters.models import seed_F
from estwork.filters.tuning import GateTuning, Tuning
from estwork.io import Log, load
from tests.fast.helpers import engine_inputs

DATASETS = Path(__file__).resolve().parents[2] / "datasets"
TOL = 1e-9
OUTPUTS = (
    "x",
    "var",
    "nees_pv",
    "filtered_x",
    "filtered_var",
    "filtered_pv_cov",
    "innov_nu",
    "innov_var_nu",
    "innov_nis",
)


def _figure8(seconds: float) -> Log:
    log = load(DATASETS / "figure8.bag", cache=False)
    t_end = int(log.imu.index[0]) + round(seconds * 1e9)

    def cut(frame: pd.DataFrame) -> pd.DataFrame:
        return frame[frame.index < t_end]

    truth = None if log.truth is None else cut(log.truth)
    return replace(log, imu=cut(log.imu), pose=cut(log.pose), truth=truth)


def _tuning(log: Log, **changes: object) -> Tuning:
    tuning = default_tuning("ekf")
    if log.meta.p_bs is not None:
        tuning = tuning.with_lever_arm(log.meta.p_bs)
    if log.meta.q_bs is not None:
        tuning = replace(tuning, sensor_rotation_xyzw=tuple(log.meta.q_bs))
    return replace(tuning, **changes)  # type: ignore[arg-type]


def _both(log: Log, tuning: Tuning) -> tuple[FastResult, FastResult]:
    """``reprocess`` (horizon 0.5 s) with the correction carried, and with every step re-run."""
    inputs = engine_inputs(log, "ekf", tuning, "truth")
    opts = {"horizon_s": 0.5}
    carried = run_fast(
        "ekf", "reprocess", inputs, tuning, strategy_options=opts, carry_corrections=True, keep_pv_cov=True
    )
    rerun = run_fast(
        "ekf", "reprocess", inputs, tuning, strategy_options=opts, carry_corrections=False, keep_pv_cov=True
    )
    assert carried.status == rerun.status == "ok"
    return carried, rerun


def _assert_close(carried: FastResult, rerun: FastResult) -> None:
    for name in OUTPUTS:
        a, b = getattr(carried, name), getattr(rerun, name)
        np.testing.assert_allclose(a, b, rtol=TOL, atol=TOL, err_msg=name)
    for name in ("done", "filtered_done", "innov_index", "innov_accepted"):
        np.testing.assert_array_equal(getattr(carried, name), getattr(rerun, name), err_msg=name)
    assert carried.counts == rerun.counts


def _random_step(seed: int) -> tuple[np.ndarray, float]:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=4)
    return quat_to_rotmat_single(q / np.linalg.norm(q)), float(rng.uniform(1e-3, 0.05))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_carried_correction_is_the_step_jacobian_applied(seed: int) -> None:
    R_wb, dt_s = _random_step(seed)
    rng = np.random.default_rng(10 + seed)
    dx, Y = rng.normal(size=9), rng.normal(size=(9, 3))
    F = seed_F(9, R_wb, dt_s, bias=True)
    want_dx, want_Y = F @ dx, F @ Y
    ekf_carry_correction(dx, Y, R_wb, dt_s)
    np.testing.assert_allclose(dx, want_dx, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(Y, want_Y, rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("seed", [0, 1])
def test_a_predict_moves_a_corrected_state_by_the_carried_correction(seed: int) -> None:
    """predict(x + δx, P − Y Yᵀ) = predict(x, P) + (F δx, −(F Y)(F Y)ᵀ), Q and the input included."""
    _, dt_s = _random_step(seed)  # the step's attitude input comes from q_wb
    rng = np.random.default_rng(20 + seed)
    q = rng.normal(size=4)
    q_wb = (q / np.linalg.norm(q)).reshape(1, 4)
    f_b = rng.normal(0.0, 3.0, (1, 3)) + np.array([0.0, 0.0, 9.81])
    fp = np.zeros(N_FP)
    fp[0] = 9.81
    fp[FP_KIN_STEP], fp[FP_Q_PP], fp[FP_Q_VV], fp[FP_BA_STEP] = 1.0, 1.6e-10, 1.6e-10, 1.6e-7
    x = rng.normal(size=9)
    A = rng.normal(size=(9, 9))
    P = A @ A.T + 9 * np.eye(9)
    dx, Y = rng.normal(size=9), 0.3 * rng.normal(size=(9, 3))
    W, R = np.zeros((8, 16, 16)), np.zeros((3, 3))
    q_cols, f_cols = vector_columns(q_wb, 1, 4), vector_columns(f_b, 1, 3)  # as the kernel reads them
    x_a, P_a = x.copy(), P.copy()
    ekf_predict(x_a, P_a, R, q_cols, f_cols, 0, dt_s, fp, W)
    x_b, P_b = x + dx, P - Y @ Y.T
    ekf_predict(x_b, P_b, R, q_cols, f_cols, 0, dt_s, fp, W)
    ekf_carry_correction(dx, Y, R, dt_s)
    np.testing.assert_allclose(x_b, x_a + dx, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(P_b, P_a - Y @ Y.T, rtol=1e-12, atol=1e-12)


def test_carrying_equals_re_running_when_poses_land_on_imu_stamps() -> None:
    log = _figure8(20.0)
    assert np.isin(log.pose.index, log.imu.index).all()
    carried, rerun = _both(log, _tuning(log))
    _assert_close(carried, rerun)
    assert carried.counts.reprocessed_steps > 0
    assert carried.filtered_x is not None and rerun.filtered_x is not None
    assert not np.array_equal(carried.filtered_x, rerun.filtered_x)  # the two took different paths


def test_carrying_equals_re_running_with_gated_and_readmitted_measurements() -> None:
    log = _figure8(20.0)
    rng = np.random.default_rng(3)
    pose = log.pose.copy()
    p = pose[["px", "py", "pz"]].to_numpy(copy=True)
    bad = rng.random(len(p)) < 0.08
    p[bad] += rng.normal(0.0, 0.5, (int(bad.sum()), 3))
    p[len(p) // 2 :, 0] += 0.3  # a lasting jump: the gate locks out, then re-admits
    pose[["px", "py", "pz"]] = p
    log = replace(log, pose=pose)
    gate = GateTuning(enabled=True, probability=0.999, max_rejections=4, max_gap_s=0.5)
    carried, rerun = _both(log, _tuning(log, gate=gate))
    _assert_close(carried, rerun)
    assert carried.counts.gate_rejections > 0
    assert carried.counts.gate_readmissions > 0


def test_carrying_equals_re_running_with_shuffled_arrivals_and_stamps_between_imu_samples() -> None:
    log = _figure8(20.0)
    rng = np.random.default_rng(7)
    pose = log.pose.copy()
    t = pose.index.to_numpy() + np.where(rng.random(len(pose)) < 0.5, 0, 2_500_000)  # half off the grid
    pose.index = pd.Index(t, name="t_ns")
    pose["t_recv_ns"] = t + rng.integers(0, 400_000_000, len(t))
    log = replace(log, pose=pose)
    carried, rerun = _both(log, _tuning(log))
    _assert_close(carried, rerun)
    assert carried.counts.reprocessed_steps > 0


def _scenario(name: str) -> tuple[Log, Tuning]:
    """figure8's first 20 s: as recorded, with gated and re-admitted poses, or with shuffled arrivals."""
    log = _figure8(20.0)
    rng = np.random.default_rng(11)
    pose = log.pose.copy()
    if name == "gated":
        p = pose[["px", "py", "pz"]].to_numpy(copy=True)
        bad = rng.random(len(p)) < 0.08
        p[bad] += rng.normal(0.0, 0.5, (int(bad.sum()), 3))
        p[len(p) // 2 :, 0] += 0.3
        pose[["px", "py", "pz"]] = p
        gate = GateTuning(enabled=True, probability=0.999, max_rejections=4, max_gap_s=0.5)
        log = replace(log, pose=pose)
        return log, _tuning(log, gate=gate)
    if name == "shuffled":
        t = pose.index.to_numpy() + np.where(rng.random(len(pose)) < 0.5, 0, 2_500_000)
        pose.index = pd.Index(t, name="t_ns")
        pose["t_recv_ns"] = t + rng.integers(0, 400_000_000, len(t))
        log = replace(log, pose=pose)
    return log, _tuning(log)


@pytest.mark.parametrize("name", ["recorded", "gated", "shuffled"])
def test_a_light_history_gives_the_numbers_of_a_full_one_bit_for_bit(name: str) -> None:
    """Keeping x and P only at the steps a late pose restores changes no output at all."""
    log, tuning = _scenario(name)
    inputs = engine_inputs(log, "ekf", tuning, "truth")
    opts = {"horizon_s": 0.5}
    light = run_fast("ekf", "reprocess", inputs, tuning, strategy_options=opts)
    full = run_fast("ekf", "reprocess", inputs, tuning, strategy_options=opts, light_history=False)
    assert light.status == full.status == "ok"
    for field in (*OUTPUTS, "done", "filtered_done", "innov_index", "innov_accepted", "innov_logdet_s"):
        np.testing.assert_array_equal(getattr(light, field), getattr(full, field), err_msg=field)
    assert light.counts == full.counts
    assert light.counts.reprocessed_steps > 0


def test_the_kept_steps_are_the_last_imu_sample_at_or_before_each_stamp_and_the_first() -> None:
    from estwork.fast.layout import IP_FIRST, IP_LIGHT, IP_STRATEGY, N_IP, STRATEGY_NAIVE, STRATEGY_REPROCESS
    from estwork.fast.loop import _kept_samples

    t_imu = np.arange(0, 100, 10, dtype=np.int64)  # samples at 0, 10, …, 90 ns
    t_meas = np.array([25, 30, 30, 89, 5, -3], dtype=np.int64)
    ip = np.zeros(N_IP, np.int64)
    ip[IP_STRATEGY], ip[IP_FIRST], ip[IP_LIGHT] = STRATEGY_REPROCESS, 1, 1
    kept = _kept_samples(ip, t_imu, t_meas)
    want = np.zeros(10, bool)
    want[[1, 2, 3, 8, 0]] = True  # the first (1), 25 → 20, 30 → 30, 89 → 80, 5 → 0; −3 before all
    np.testing.assert_array_equal(kept, want)
    ip[IP_LIGHT] = 0
    assert _kept_samples(ip, t_imu, t_meas).all()
    ip[IP_STRATEGY] = STRATEGY_NAIVE
    assert _kept_samples(ip, t_imu, t_meas).shape == (1,)


@pytest.mark.parametrize("name", ["eskf", "ukf", "ukf-eskf"])
def test_a_light_history_re_runs_every_filter_to_the_numbers_of_a_full_one(name: str) -> None:
    """The re-running filters restore only the step at or before a stamp: the rest may stay light."""
    log, _ = _scenario("shuffled")
    log = replace(log, imu=log.imu.iloc[:1200], pose=log.pose[log.pose.index < log.imu.index[1200]])
    tuning = default_tuning(name)
    if log.meta.p_bs is not None:
        tuning = tuning.with_lever_arm(log.meta.p_bs)
    inputs = engine_inputs(log, name, tuning, "truth")
    light = run_fast(name, "reprocess", inputs, tuning, strategy_options={"horizon_s": 0.5})
    full = run_fast(
        name, "reprocess", inputs, tuning, strategy_options={"horizon_s": 0.5}, light_history=False
    )
    assert light.status == full.status == "ok"
    for field in (*OUTPUTS, "done", "filtered_done", "innov_index", "innov_accepted"):
        np.testing.assert_array_equal(getattr(light, field), getattr(full, field), err_msg=field)
    assert light.counts == full.counts
    assert light.counts.reprocessed_steps > 0


def test_a_restore_of_a_light_step_runs_the_replay_again_keeping_every_step(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The kernel's STATUS_LIGHT (a restore reached a step without x and P) is never the answer."""
    from estwork.fast import api
    from estwork.fast.layout import C_STATUS, IP_LIGHT, STATUS_LIGHT

    log, tuning = _scenario("recorded")
    inputs = engine_inputs(log, "ekf", tuning, "truth")
    want = run_fast("ekf", "reprocess", inputs, tuning, light_history=False)
    real = api.run_events
    calls: list[int] = []

    def refuse_light(*args: object) -> None:
        ip, counts = args[0], args[10]
        calls.append(int(ip[IP_LIGHT]))  # type: ignore[index]
        if ip[IP_LIGHT]:  # type: ignore[index]
            time.sleep(0.2)  # the refused run's time counts in wall_s too
            counts[C_STATUS] = STATUS_LIGHT  # type: ignore[index]
            return
        real(*args)

    monkeypatch.setattr(api, "run_events", refuse_light)
    got = run_fast("ekf", "reprocess", inputs, tuning)
    assert calls == [1, 0]
    assert got.status == "ok"
    assert got.wall_s >= 0.2
    for field in OUTPUTS:
        np.testing.assert_array_equal(getattr(got, field), getattr(want, field), err_msg=field)
