"""``replay(..., backend="fast" | "auto")`` equals ``backend="filterpy"`` to 1e-9 through the engine."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from estwork.errors import FilterError, OosmError
from estwork.filters import default_tuning
from estwork.filters.tuning import GateTuning, Tuning, load_tuning
from estwork.io import Log, load
from estwork.replay import DivergenceError, Estimates, replay
from estwork.replay.backends import auto_backend, backend_for

DATASETS = Path(__file__).resolve().parents[2] / "datasets"
TOL = 1e-9
SIGMA_TOL = 1e-7
"""The sigma-point filters' tolerance (see tests/fast/test_kernels.py ``SIGMA_TOL``)."""
COUNTS = (
    "imu_steps",
    "updates_applied",
    "updates_gated",
    "updates_dropped",
    "updates_too_late",
    "gate_readmissions",
    "reprocessed_steps",
)
OPTIONS: dict[str, dict[str, float]] = {
    "naive": {},
    "drop": {"tolerance_s": 0.05},
    "reprocess": {"horizon_s": 0.5},
}


def _figure8(seconds: float = 20.0) -> Log:
    log = load(DATASETS / "figure8.bag", cache=False)
    t_end = int(log.imu.index[0]) + round(seconds * 1e9)

    def cut(frame: pd.DataFrame) -> pd.DataFrame:
        return frame[frame.index < t_end]

    return replace(
        log, imu=cut(log.imu), pose=cut(log.pose), truth=None if log.truth is None else cut(log.truth)
    )


@pytest.fixture(scope="module")
def figure8() -> Log:
    return _figure8()


FILTERS = ("ekf", "eskf", "ukf", "ukf-eskf")
SECONDS = {"ekf": 20.0, "eskf": 20.0, "ukf": 12.0, "ukf-eskf": 6.0}
"""How much of the 20 s figure-eight each filter replays (the filterpy UKFs are slow)."""


def _head(log: Log, seconds: float) -> Log:
    t_end = int(log.imu.index[0]) + round(seconds * 1e9)

    def cut(frame: pd.DataFrame) -> pd.DataFrame:
        return frame[frame.index < t_end]

    return replace(
        log, imu=cut(log.imu), pose=cut(log.pose), truth=None if log.truth is None else cut(log.truth)
    )


def _tuning(name: str, log: Log, **changes: object) -> Tuning:
    tuning = default_tuning(name)
    if log.meta.p_bs is not None:
        tuning = tuning.with_lever_arm(log.meta.p_bs)
    if log.meta.q_bs is not None:
        tuning = replace(tuning, sensor_rotation_xyzw=tuple(log.meta.q_bs))
    return replace(tuning, **changes)  # type: ignore[arg-type]


def _close(a: pd.DataFrame, b: pd.DataFrame, what: str, tol: float) -> None:
    assert list(a.columns) == list(b.columns), what
    np.testing.assert_array_equal(a.index.to_numpy(), b.index.to_numpy(), err_msg=what)
    np.testing.assert_allclose(
        a.to_numpy(dtype=np.float64), b.to_numpy(dtype=np.float64), rtol=tol, atol=tol, err_msg=what
    )


def _assert_same(fast: Estimates, ref: Estimates) -> None:
    tol = SIGMA_TOL if fast.filter_name.startswith("ukf") else TOL
    _close(fast.states, ref.states, "states", tol)
    _close(fast.innovations, ref.innovations, "innovations", tol)
    assert (fast.filtered is None) == (ref.filtered is None)
    if fast.filtered is not None and ref.filtered is not None:
        _close(fast.filtered, ref.filtered, "filtered", tol)
    assert {k: fast.stats[k] for k in COUNTS} == {k: ref.stats[k] for k in COUNTS}
    assert (fast.pv_cov is None) == (ref.pv_cov is None)
    if fast.pv_cov is not None and ref.pv_cov is not None:
        np.testing.assert_allclose(fast.pv_cov, ref.pv_cov, rtol=tol, atol=tol)
    assert (fast.filter_name, fast.strategy) == (ref.filter_name, ref.strategy)


def _both(
    log: Log, name: str, strategy: str, tuning: Tuning, backend: str = "fast"
) -> tuple[Estimates, Estimates]:
    kw = {"init": "truth", "strategy_options": OPTIONS[strategy]}
    ref = replay(log, name, strategy, tuning, backend="filterpy", **kw)  # type: ignore[arg-type]
    fast = replay(log, name, strategy, tuning, backend=backend, **kw)  # type: ignore[arg-type]
    assert (ref.backend, fast.backend) == ("filterpy", "fast")  # a kernel ran (auto included), not filterpy
    return fast, ref


@pytest.mark.parametrize("name", FILTERS)
@pytest.mark.parametrize("strategy", ["naive", "drop", "reprocess"])
def test_fast_backend_equals_filterpy_on_figure8(figure8: Log, name: str, strategy: str) -> None:
    log = _head(figure8, SECONDS[name])
    fast, ref = _both(log, name, strategy, _tuning(name, log))
    assert ref.stats["updates_applied"] > 0
    _assert_same(fast, ref)


@pytest.mark.parametrize("name", ["ekf", "ukf"])
@pytest.mark.parametrize("strategy", ["naive", "drop", "reprocess"])
def test_fast_backend_equals_filterpy_with_a_force_aligned_orientation(
    figure8: Log, name: str, strategy: str
) -> None:
    log = _head(figure8, SECONDS[name])
    c3 = load_tuning(Path(__file__).parents[2] / "estwork" / "filters" / "tunings" / "euroc_c3_sim.toml")
    tuning = _tuning(name, log, imu_orientation="force_aligned", process=c3.process)  # the C3 densities
    fast, ref = _both(log, name, strategy, tuning)
    attitude = replay(
        log, name, strategy, replace(tuning, imu_orientation="attitude"), backend="fast",
        init="truth", strategy_options=OPTIONS[strategy],
    )  # fmt: skip
    assert not np.allclose(fast.states.to_numpy(), attitude.states.to_numpy())  # the option is read
    _assert_same(fast, ref)


@pytest.mark.parametrize("name", ["ekf", "ukf"])
@pytest.mark.parametrize("strategy", ["naive", "drop", "reprocess"])
def test_fast_backend_equals_filterpy_with_poses_stamped_between_imu_samples(
    figure8: Log, name: str, strategy: str
) -> None:
    # every reprocess step is then cut at the stamp; the ekf/ukf measure with the attitude
    # interpolated to it
    log = _head(figure8, SECONDS[name])
    pose = log.pose.copy()
    pose.index = pose.index + 3_000_000
    pose["t_recv_ns"] = pose["t_recv_ns"].to_numpy() + 3_000_000
    log = replace(log, pose=pose)
    assert not set(pose.index.to_numpy().tolist()) & set(log.imu.index.to_numpy().tolist())
    fast, ref = _both(log, name, strategy, _tuning(name, log))
    assert ref.stats["updates_applied"] > 0
    _assert_same(fast, ref)


@pytest.mark.parametrize("name", ["ekf", "ukf"])
def test_a_cut_after_a_repeated_imu_stamp_starts_from_the_attitude_the_filter_holds(
    figure8: Log, name: str
) -> None:
    # sample k+1 repeated at its own stamp with another orientation: the filter skips it (no time
    # passes), so a pose between k+1 and k+2 is measured from sample k+1's attitude, not the repeat's
    log = _head(figure8, 3.0)
    imu, k = log.imu, 40
    dup = imu.iloc[[k + 1]].copy()
    dup[["qx", "qy", "qz", "qw"]] = imu[["qx", "qy", "qz", "qw"]].iloc[k + 5].to_numpy()
    imu = pd.concat([imu.iloc[: k + 2], dup, imu.iloc[k + 2 :]])
    t_pose = int(log.imu.index[k + 1]) + 4_000_000
    pose = log.pose[log.pose.index > t_pose + 50_000_000].copy()
    extra = log.pose.iloc[[0]].copy()
    extra.index = pd.Index([t_pose], name=log.pose.index.name)
    extra["t_recv_ns"] = t_pose + 60_000_000
    log = replace(log, imu=imu, pose=pd.concat([extra, pose]))
    fast, ref = _both(log, name, "reprocess", _tuning(name, log))
    tol = SIGMA_TOL if name == "ukf" else TOL
    _close(fast.states, ref.states, "states", tol)  # (the compensated frames differ in the repeated row)
    _close(fast.innovations, ref.innovations, "innovations", tol)


@pytest.mark.parametrize("name", FILTERS)
def test_fast_backend_equals_filterpy_with_the_gate_and_late_poses(figure8: Log, name: str) -> None:
    rng = np.random.default_rng(3)
    figure8 = _head(figure8, SECONDS[name])
    pose = figure8.pose.copy()
    p = pose[["px", "py", "pz"]].to_numpy(copy=True)
    bad = rng.random(len(p)) < 0.08
    p[bad] += rng.normal(0.0, 0.5, (int(bad.sum()), 3))
    p[len(p) // 2 :, 0] += 0.3  # a lasting offset: locked out, then re-admitted
    pose[["px", "py", "pz"]] = p
    t = pose.index.to_numpy()
    pose["t_recv_ns"] = t + rng.integers(50_000_000, 400_000_000, len(t))  # out of order too
    log = replace(figure8, pose=pose)
    gate = GateTuning(enabled=True, probability=0.999, max_rejections=4, max_gap_s=0.5)
    fast, ref = _both(log, name, "reprocess", _tuning(name, log, gate=gate), backend="auto")
    assert ref.stats["updates_gated"] > 0
    assert ref.stats["gate_readmissions"] > 0
    _assert_same(fast, ref)


def test_auto_picks_the_kernel_only_where_it_runs_the_replay_exactly(figure8: Log) -> None:
    from estwork.filters import make_filter
    from estwork.oosm.registry import strategy_options
    from estwork.replay.backends import ReplayJob
    from estwork.replay.inputs import prepare_inputs

    tuning = _tuning("ekf", figure8)
    inputs = prepare_inputs(figure8)

    def job(name: str, inp: object = inputs) -> ReplayJob:
        return ReplayJob(inp, make_filter(name, tuning), "naive", strategy_options("naive", {}), tuning)  # type: ignore[arg-type]

    assert auto_backend(job("ekf")) == "fast"
    assert auto_backend(job("ukf")) == "fast"
    assert auto_backend(job("ukf-eskf")) == "fast"
    assert auto_backend(job("ekf-nobias")) == "filterpy"
    shuffled = replace(inputs, imu_t_recv_ns=inputs.imu_t_recv_ns[::-1].copy())
    assert auto_backend(job("ekf", shuffled)) == "filterpy"
    no_q = replace(inputs, q_wb=None)
    assert auto_backend(job("ekf", no_q)) == "filterpy"
    assert auto_backend(job("ukf", no_q)) == "filterpy"
    assert auto_backend(job("eskf", no_q)) == "fast"
    assert auto_backend(job("ukf-eskf", no_q)) == "fast"


def test_auto_falls_back_to_filterpy_for_a_filter_without_kernel(figure8: Log) -> None:
    log = _figure8(3.0)
    tuning = _tuning("ekf-nobias", log)
    ref = replay(log, "ekf-nobias", "naive", tuning, init="truth", backend="filterpy")
    auto = replay(log, "ekf-nobias", "naive", tuning, init="truth", backend="auto")
    assert auto.backend == "filterpy"
    _assert_same(auto, ref)


def test_fast_refuses_a_filter_without_kernel_and_unknown_names_list_the_backends(figure8: Log) -> None:
    with pytest.raises(FilterError, match="backend fast"):
        replay(_figure8(2.0), "ekf-nobias", "naive", _tuning("ekf-nobias", figure8), backend="fast")
    with pytest.raises(OosmError, match="'auto', 'fast', 'filterpy'"):
        backend_for("nope")


@pytest.mark.parametrize("name", ["eskf", "ukf", "ukf-eskf"])
def test_fast_backend_raises_divergence_with_the_estimates_so_far(figure8: Log, name: str) -> None:
    log = _head(figure8, 3.0)
    imu = log.imu.copy()
    k = len(imu) // 2
    imu.iloc[k:, imu.columns.get_loc("ax")] = np.inf
    log = replace(log, imu=imu)
    tuning = _tuning(name, log)
    errors = []
    for backend in ("filterpy", "fast"):
        with pytest.raises(DivergenceError) as info:
            replay(log, name, "naive", tuning, init="truth", backend=backend)
        errors.append(info.value.estimates)
    ref, fast = errors
    assert 0 < len(fast.states) < len(log.imu)
    tol = SIGMA_TOL if name.startswith("ukf") else TOL
    _close(fast.states, ref.states, "states", tol)
    _close(fast.innovations, ref.innovations, "innovations", tol)
