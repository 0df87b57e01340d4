"""The batched kernel equals N single compiled runs, tuning by tuning, to 1e-9."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from estwork.errors import FilterError
from estwork.fast.api import FastInputs, FastResult, run_fast
from estwork.fast.batch_api import noise_only_differs, run_batch
from estwork.fast.sweep import batch_logliks, can_batch, replay_batch
from estwork.filters import default_tuning
from estwork.filters.tuning import GateTuning, Tuning
from estwork.io import Log, load
from estwork.replay import replay
from tests.fast.helpers import engine_inputs

DATASETS = Path(__file__).resolve().parents[2] / "datasets"
TOL = 1e-9
OPTIONS: dict[str, dict[str, float]] = {
    "naive": {},
    "drop": {"tolerance_s": 0.15},
    "reprocess": {"horizon_s": 0.5},
}


@pytest.fixture(scope="module")
def figure8() -> Log:
    log = load(DATASETS / "figure8.bag", cache=False)
    t_end = int(log.imu.index[0]) + round(12.0 * 1e9)

    def cut(frame: pd.DataFrame) -> pd.DataFrame:
        return frame[frame.index < t_end]

    return replace(
        log, imu=cut(log.imu), pose=cut(log.pose), truth=None if log.truth is None else cut(log.truth)
    )


def _base(log: Log, **changes: object) -> Tuning:
    tuning = default_tuning("ekf")
    if log.meta.p_bs is not None:
        tuning = tuning.with_lever_arm(log.meta.p_bs)
    if log.meta.q_bs is not None:
        tuning = replace(tuning, sensor_rotation_xyzw=tuple(log.meta.q_bs))
    return replace(tuning, **changes)  # type: ignore[arg-type]


def _tunings(base: Tuning, n: int, seed: int = 3) -> list[Tuning]:
    """``n`` noise tunings spread over decades; one with per-step variances, one with message variances."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        proc = replace(
            base.process,
            accel_noise_density_mps2_per_rthz=float(10 ** rng.uniform(-3.5, -1.0)),
            accel_bias_rw_mps3_per_rthz=float(10 ** rng.uniform(-4.0, -1.5)),
        )
        if k == 1:
            proc = replace(proc, position_step_var_m2=1e-9, velocity_step_var_m2ps2=1e-6)
        if k == 2:
            proc = replace(proc, accel_bias_step_var_m2ps4=1e-8)
        meas = replace(
            base.measurement,
            position_std_m=float(10 ** rng.uniform(-3.0, -1.0)),
            use_message_covariance=k == 3,
        )
        out.append(replace(base, process=proc, measurement=meas))
    return out


def _assert_result_close(batch: FastResult, single: FastResult) -> None:
    np.testing.assert_array_equal(batch.done, single.done)
    done = single.done
    np.testing.assert_allclose(batch.x[done], single.x[done], rtol=TOL, atol=TOL, err_msg="x")
    for what in ("pv_cov", "filtered_pv_cov"):  # the blocks kept for the NEES, where kept
        ours, theirs = getattr(batch, what), getattr(single, what)
        assert (ours is None) == (theirs is None), what
        if ours is not None:
            rows = done if what == "pv_cov" else single.filtered_done
            np.testing.assert_allclose(ours[rows], theirs[rows], rtol=TOL, atol=TOL, err_msg=what)
    np.testing.assert_allclose(batch.var[done], single.var[done], rtol=TOL, atol=TOL, err_msg="var")
    np.testing.assert_array_equal(batch.innov_index, single.innov_index)
    np.testing.assert_array_equal(batch.innov_accepted, single.innov_accepted)
    assert (batch.filtered_done is None) == (single.filtered_done is None)
    if single.filtered_done is not None and single.filtered_x is not None and single.filtered_var is not None:
        assert batch.filtered_x is not None and batch.filtered_var is not None
        np.testing.assert_array_equal(batch.filtered_done, single.filtered_done)
        f_done = single.filtered_done
        np.testing.assert_allclose(batch.filtered_x[f_done], single.filtered_x[f_done], rtol=TOL, atol=TOL)
        np.testing.assert_allclose(
            batch.filtered_var[f_done], single.filtered_var[f_done], rtol=TOL, atol=TOL
        )
    for what in ("innov_nu", "innov_var_nu", "innov_logdet_s", "innov_nis"):
        np.testing.assert_allclose(
            getattr(batch, what), getattr(single, what), rtol=TOL, atol=TOL, err_msg=what, equal_nan=True
        )
    assert batch.counts == single.counts
    assert batch.status == single.status


def _loglik(r: FastResult) -> float:
    ok = r.innov_accepted
    return float(-0.5 * np.sum(3 * np.log(2 * np.pi) + r.innov_logdet_s[ok] + r.innov_nis[ok]))


def _inputs(log: Log, tuning: Tuning) -> FastInputs:
    return engine_inputs(log, "ekf", tuning, "truth")


@pytest.mark.parametrize("strategy", ["naive", "drop", "reprocess"])
def test_batched_ekf_equals_a_single_compiled_run_of_every_tuning(figure8: Log, strategy: str) -> None:
    base = _base(figure8)
    tunings = _tunings(base, 6)
    inputs = _inputs(figure8, base)
    opts = OPTIONS[strategy]
    batch = run_batch("ekf", strategy, inputs, tunings, strategy_options=opts, record=True, keep_pv_cov=True)
    assert batch.status == ("ok",) * len(tunings)
    for k, tuning in enumerate(tunings):
        single = run_fast("ekf", strategy, inputs, tuning, strategy_options=opts, keep_pv_cov=True)
        _assert_result_close(batch.result(k), single)
        assert batch.loglik[k] == pytest.approx(_loglik(single), rel=TOL, abs=TOL)
    assert len(set(np.round(batch.loglik, 6))) == len(tunings)  # the tunings really differ


def test_batched_reprocess_cuts_steps_as_a_single_run_with_poses_between_imu_samples(figure8: Log) -> None:
    # each pose 3 ms after an IMU stamp: every update cuts a step and measures with the slerped attitude
    pose = figure8.pose.copy()
    pose.index = pose.index + 3_000_000
    pose["t_recv_ns"] = pose["t_recv_ns"].to_numpy() + 3_000_000
    log = replace(figure8, pose=pose)
    base = _base(log)
    tunings = _tunings(base, 3)
    inputs = _inputs(log, base)
    batch = run_batch("ekf", "reprocess", inputs, tunings, strategy_options=OPTIONS["reprocess"], record=True)
    for k, tuning in enumerate(tunings):
        single = run_fast("ekf", "reprocess", inputs, tuning, strategy_options=OPTIONS["reprocess"])
        _assert_result_close(batch.result(k), single)


@pytest.mark.parametrize("strategy", ["naive", "reprocess"])
def test_batched_ekf_gates_and_readmits_each_tuning_as_its_single_run(figure8: Log, strategy: str) -> None:
    base = _base(figure8, gate=GateTuning(enabled=True, probability=0.5, max_rejections=2, max_gap_s=0.3))
    tunings = _tunings(base, 5, seed=7)
    inputs = _inputs(figure8, base)
    opts = OPTIONS[strategy]
    batch = run_batch("ekf", strategy, inputs, tunings, strategy_options=opts, record=True)
    gated = 0
    for k, tuning in enumerate(tunings):
        single = run_fast("ekf", strategy, inputs, tuning, strategy_options=opts)
        _assert_result_close(batch.result(k), single)
        assert batch.loglik[k] == pytest.approx(_loglik(single), rel=TOL, abs=TOL)
        gated += single.counts.updates_gated
    assert gated > 0 and any(c.gate_readmissions > 0 for c in batch.counts)


def test_batch_without_record_gives_the_same_likelihoods(figure8: Log) -> None:
    base = _base(figure8)
    tunings = _tunings(base, 4)
    inputs = _inputs(figure8, base)
    full = run_batch("ekf", "naive", inputs, tunings, record=True)
    lean = run_batch("ekf", "naive", inputs, tunings)
    np.testing.assert_array_equal(lean.loglik, full.loglik)
    assert lean.x is None
    with pytest.raises(ValueError, match="record=True"):
        lean.result(0)


def test_a_tuning_that_fails_is_marked_and_the_others_are_untouched(figure8: Log) -> None:
    base = _base(figure8)
    tunings = _tunings(base, 3)
    inputs = _inputs(figure8, base)
    x0 = np.repeat(inputs.x0[None, :], 3, axis=0)
    P0 = np.repeat(inputs.P0[None, :, :], 3, axis=0)
    P0[1, 4, 4] = np.nan
    batch = run_batch("ekf", "naive", inputs, tunings, initial=(x0, P0), record=True)
    assert batch.status[1] == "covariance_not_finite"
    assert batch.fail_index[1] == inputs.first + 1
    assert batch.status[0] == batch.status[2] == "ok"
    for k in (0, 2):
        _assert_result_close(batch.result(k), run_fast("ekf", "naive", inputs, tunings[k]))


@pytest.mark.parametrize("strategy", ["drop", "reprocess"])
def test_replay_batch_equals_the_fast_replay_of_every_tuning(figure8: Log, strategy: str) -> None:
    base = _base(figure8)
    tunings = _tunings(base, 3)
    kw = OPTIONS[strategy]
    batch = replay_batch(figure8, "ekf", strategy, tunings, init="truth", strategy_options=kw)
    logliks = batch_logliks(figure8, "ekf", strategy, tunings, init="truth", strategy_options=kw)
    for tuning, est, ll in zip(tunings, batch, logliks, strict=True):
        ref = replay(figure8, "ekf", strategy, tuning, init="truth", strategy_options=kw, backend="fast")
        assert est is not None and ll is not None
        assert (est.filtered is None) == (ref.filtered is None)
        frames = [(est.states, ref.states), (est.innovations, ref.innovations)]
        if est.filtered is not None and ref.filtered is not None:
            frames.append((est.filtered, ref.filtered))
        for frame, ref_frame in frames:
            assert list(frame.columns) == list(ref_frame.columns)
            np.testing.assert_array_equal(frame.index.to_numpy(), ref_frame.index.to_numpy())
            np.testing.assert_allclose(
                frame.to_numpy(dtype=np.float64), ref_frame.to_numpy(dtype=np.float64), rtol=TOL, atol=TOL
            )
        assert est.pv_cov is not None and ref.pv_cov is not None
        np.testing.assert_allclose(est.pv_cov, ref.pv_cov, rtol=TOL, atol=TOL)
        assert est.stats.updates_applied == ref.stats.updates_applied
        ok = ref.innovations["accepted"].to_numpy(dtype=bool)
        terms = ref.innovations[["dim", "logdet_S", "nis"]].to_numpy()[ok]
        expected = -0.5 * float(np.sum(terms[:, 0] * np.log(2 * np.pi) + terms[:, 1] + terms[:, 2]))
        assert ll == pytest.approx(expected, rel=TOL)


def test_batch_refuses_what_it_cannot_run_exactly(figure8: Log) -> None:
    base = _base(figure8)
    inputs = _inputs(figure8, base)
    other = replace(base, gravity_mps2=9.8)
    assert noise_only_differs(base, _tunings(base, 2)[1])
    assert not noise_only_differs(base, other)
    assert not can_batch("ekf", "horizon", [base]) and not can_batch("eskf", "naive", [base])
    assert not can_batch("ekf", "naive", [base, other]) and not can_batch("ekf", "naive", [])
    with pytest.raises(FilterError, match="no batched kernel"):
        run_batch("eskf", "naive", inputs, [base])
    with pytest.raises(ValueError, match="only in their process and measurement noise"):
        run_batch("ekf", "naive", inputs, [base, other])
    with pytest.raises(ValueError, match="at least one tuning"):
        run_batch("ekf", "naive", inputs, [])
    aligned = replace(base, imu_orientation="force_aligned")
    assert not can_batch("ekf", "naive", [aligned, aligned])  # replayed one by one instead
    with pytest.raises(ValueError, match="force_aligned"):
        run_batch("ekf", "naive", inputs, [aligned])
    with pytest.raises(ValueError, match="can_batch"):
        replay_batch(figure8, "ekf", "larsen", [base])
