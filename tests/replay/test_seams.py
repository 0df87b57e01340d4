"""The replay's seams: the stepper driven live, recorders, backends, typed stats."""

from __future__ import annotations

import numpy as np
import pytest

from estwork.errors import OosmError
from estwork.filters import Estimate, Innovation, Measurement, Tuning, make_filter
from estwork.oosm import Gate, make_strategy
from estwork.replay import (
    BACKENDS,
    Estimates,
    OnlineRecorder,
    Replayer,
    ReplayJob,
    ReplayStats,
    prepare_inputs,
    register_backend,
    replay,
)
from estwork.replay.init import initial_covariance, initial_state
from estwork.sim.kinematic import SyntheticSpec, synthetic_log
from estwork.typing import FloatArray

TUNING = Tuning(lever_arm_m=(0.03, -0.07, 0.1))
LOG = synthetic_log(SyntheticSpec(duration_s=2.0), seed=4)


class _Tally:
    """A user recorder: counts what it is handed."""

    def __init__(self) -> None:
        self.online: list[int] = []
        self.innovations = 0
        self.compensated: list[int] = []

    def on_online(self, k: int, t_ns: int, x: FloatArray, P: FloatArray) -> None:
        self.online.append(t_ns)

    def on_innovation(self, z: Measurement, innovation: Innovation) -> None:
        self.innovations += 1

    def on_compensated(self, estimate: Estimate) -> None:
        self.compensated.append(estimate.t_ns)


def test_a_live_driven_replayer_gives_what_replay_gives() -> None:
    """``fly`` pushes samples and measurements one by one; the estimates are those of replay()."""
    ref = replay(LOG, make_filter("eskf", TUNING), "reprocess", TUNING, init="truth")
    inputs = prepare_inputs(LOG)
    f = make_filter("eskf", TUNING)
    t0 = inputs.t0_ns
    f.initialize(initial_state(f, LOG, TUNING, "truth", t0), initial_covariance(f, TUNING), t0)
    f.predict(inputs.imu_sample(0))
    online = OnlineRecorder(f, inputs.imu_t_ns)
    live = Replayer(f, make_strategy("reprocess", f, Gate(TUNING.gate)), [online])
    live.start(0)
    seen = []
    for kind, i in zip(inputs.event_kind, inputs.event_index, strict=True):
        if kind == 0 and i > 0:
            seen.append(live.push_imu(inputs.imu_sample(int(i))).x[0])
        elif kind == 1:
            live.push_measurement(inputs.measurement(int(i)))
    assert online.frame().equals(ref.states)
    assert live.estimate().x[0] == seen[-1] == ref.states["px"].iloc[-1]


def test_user_recorders_see_every_online_estimate_innovation_and_compensated_state() -> None:
    tally = _Tally()
    est = replay(LOG, make_filter("ekf", TUNING), "reprocess", TUNING, init="truth", recorders=[tally])
    assert tally.online == est.states.index.tolist()
    assert tally.innovations == len(est.innovations)
    assert est.filtered is not None
    assert sorted(set(tally.compensated)) == est.filtered.index.tolist()


def test_a_registered_backend_runs_the_whole_replay() -> None:
    calls: list[ReplayJob] = []

    @register_backend("test-recording")
    def _recording(job: ReplayJob) -> Estimates:
        calls.append(job)
        return BACKENDS["filterpy"](job)

    try:
        est = replay(LOG, "ekf", "naive", TUNING, init="truth", backend="test-recording")
    finally:
        del BACKENDS["test-recording"]
    (job,) = calls
    assert job.inputs.n_imu == len(LOG.imu) and job.inputs.n_meas == len(LOG.pose)
    assert job.filt.name == "ekf" and job.strategy == "naive"
    assert len(est.states) == len(LOG.imu)
    # "fast" is a plugin entry now (imported on first use), so an unknown name lists it too
    with pytest.raises(
        OosmError, match=r"Unknown replay backend 'nope'; choose one of \['auto', 'fast', 'filterpy'\]"
    ):
        replay(LOG, "ekf", "naive", TUNING, backend="nope")


def test_stats_are_typed_and_keep_their_metrics_keys() -> None:
    est = replay(LOG, "ekf", "naive", TUNING, init="truth")
    assert isinstance(est.stats, ReplayStats)
    d = est.stats.as_dict()
    assert list(d) == [
        "imu_steps",
        "updates_applied",
        "updates_gated",
        "updates_dropped",
        "updates_too_late",
        "updates_after_end",
        "gate_readmissions",
        "reprocessed_steps",
        "wall_s",
        "imu_steps_per_s",
    ]
    assert d["imu_steps"] == est.stats.imu_steps == est.stats["imu_steps"] == len(LOG.imu) - 1
    assert est.stats.imu_steps_per_s == pytest.approx(est.stats.imu_steps / est.stats.wall_s)


def test_the_position_velocity_covariance_is_recorded_only_with_truth_to_score() -> None:
    from estwork.io import Log

    with_truth = replay(LOG, "ekf", "naive", TUNING, init="truth")
    assert with_truth.pv_cov is not None and with_truth.pv_cov.shape == (len(LOG.imu), 6, 6)
    np.testing.assert_allclose(
        np.diagonal(with_truth.pv_cov, axis1=1, axis2=2),
        with_truth.states[[f"var_{c}" for c in ["px", "py", "pz", "vx", "vy", "vz"]]],
    )
    bare = Log(LOG.imu, LOG.pose, None, LOG.meta)
    assert replay(bare, "ekf", "naive", TUNING, init="data").pv_cov is None
