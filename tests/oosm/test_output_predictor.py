"""``horizon``'s output predictor: its plain-float model equals the filter's, its covariance window
composes the filter's own propagation, and re-anchoring its coordinates changes nothing."""

from __future__ import annotations

import numpy as np
import pytest

from estwork.conventions import quat_exp_floats, quat_exp_single, quat_to_rotmat_floats
from estwork.filters import Tuning, make_filter
from estwork.filters.base import ImuSample
from estwork.filters.models import INS_F_BLOCKS, ins_F, ins_F_floats
from estwork.oosm import HorizonOptions, output_predictor
from estwork.oosm.output_predictor import OutputPredictor
from estwork.replay import replay
from estwork.sim.kinematic import SyntheticSpec, synthetic_log

TUNING = Tuning(lever_arm_m=(0.03, -0.07, 0.1))


@pytest.mark.parametrize("seed", range(5))
def test_the_plain_float_transition_is_the_filter_models(seed: int) -> None:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    x_nom = np.concatenate([rng.normal(size=6), q, rng.normal(0, 0.1, 3), rng.normal(0, 0.01, 3)])
    omega_b, f_b, dt_s = rng.normal(0, 2, 3), rng.normal(0, 5, 3) + np.array([0, 0, 9.8]), 0.004
    a_b = f_b - x_nom[10:13]
    phi = (omega_b - x_nom[13:16]) * dt_s
    phi_f = (float(phi[0]), float(phi[1]), float(phi[2]))
    R_wb = quat_to_rotmat_floats((float(q[0]), float(q[1]), float(q[2]), float(q[3])))
    F = np.eye(15)
    F[0:3, 3:6] = dt_s * np.eye(3)
    a_f = (float(a_b[0]), float(a_b[1]), float(a_b[2]))
    F.ravel()[INS_F_BLOCKS] = ins_F_floats(R_wb, a_f, phi_f, quat_exp_floats(phi_f), dt_s)
    np.testing.assert_allclose(F, ins_F(x_nom, omega_b, f_b, dt_s), rtol=0, atol=1e-14)
    np.testing.assert_allclose(quat_exp_floats(phi_f), quat_exp_single(phi), rtol=0, atol=1e-15)


@pytest.mark.parametrize("anchor_steps", [30, 10_000])
@pytest.mark.parametrize("filter_name", ["ekf", "ekf-nobias", "ekf-lever", "eskf"])
def test_uncorrected_the_online_covariance_is_the_filters_own_propagation(
    filter_name: str, anchor_steps: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    # no measurement: the predictor's states are the filter's own predictions, so its F are the filter's
    # and the window (the delayed filter trailing 25 samples behind) composes exactly what the filter does
    log = synthetic_log(SyntheticSpec(duration_s=1.0, omega_radps=2.0, radius_m=1.5), seed=4)
    imu = log.imu
    cols = [c for c in ("qx", "qy", "qz", "qw") if c in imu.columns]
    samples = [
        ImuSample(
            int(t),
            imu.loc[t, ["wx", "wy", "wz"]].to_numpy(dtype=float),
            imu.loc[t, ["ax", "ay", "az"]].to_numpy(dtype=float),
            imu.loc[t, cols].to_numpy(dtype=float) if len(cols) == 4 else None,
        )
        for t in imu.index
    ]
    delayed, ahead = make_filter(filter_name, TUNING), make_filter(filter_name, TUNING)
    n, m = len(delayed.state_names), len(delayed.cov_names)
    x0 = np.zeros(n)
    x0[3:6] = (0.5, -0.2, 0.1)
    if "qw" in delayed.state_names:
        x0[delayed.state_names.index("qw")] = 1.0
    P0 = np.diag(np.linspace(1e-4, 1e-2, m))
    monkeypatch.setattr(output_predictor, "_ANCHOR_STEPS", anchor_steps)
    for f in (delayed, ahead):
        f.initialize(x0, P0, samples[0].t_ns)
        f.predict(samples[0])  # the inputs at t0
    predictor = OutputPredictor(delayed)
    lag = 25
    for k, sample in enumerate(samples[1:], start=1):
        predictor.step(sample)
        ahead.predict(sample)
        if k > lag:
            delayed.predict(samples[k - lag])
            predictor.advance()
        est, ref = delayed.estimate(), ahead.estimate()
        p, v, _ = predictor.state()
        np.testing.assert_allclose(p, ref.x[0:3], rtol=0, atol=1e-9)
        np.testing.assert_allclose(v, ref.x[3:6], rtol=0, atol=1e-9)
        scale = np.sqrt(np.outer(np.diag(ref.P), np.diag(ref.P)))
        assert np.max(np.abs(predictor.covariance(est.P) - ref.P) / scale) < 1e-9


@pytest.mark.parametrize("filter_name", ["ekf", "eskf"])
def test_re_anchoring_the_raw_coordinates_leaves_the_online_estimate(
    filter_name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    log = synthetic_log(SyntheticSpec(duration_s=3.0, omega_radps=2.0, radius_m=1.5), seed=6)
    opts = HorizonOptions(delay_s=0.1)
    ref = replay(log, filter_name, "horizon", TUNING, init="truth", strategy_options=opts)
    monkeypatch.setattr(output_predictor, "_REBASE_NS", 200_000_000)  # every 0.2 s instead of 10 s
    est = replay(log, filter_name, "horizon", TUNING, init="truth", strategy_options=opts)
    np.testing.assert_allclose(est.states.to_numpy(), ref.states.to_numpy(), rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize(("filter_name", "tol"), [("ekf", 1e-9), ("ekf-lever", 1e-9), ("eskf", 1e-2)])
def test_the_carried_online_covariance_is_the_delayed_one_propagated_over_the_window(
    filter_name: str, tol: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    # carried through updates and anchored now and then vs propagated afresh over the window at every
    # step: the seed's F are the filter's own (equal to round-off), the INS's linearised where the
    # predictor was (within 1e-2 of the variances)
    log = synthetic_log(SyntheticSpec(duration_s=3.0, omega_radps=2.0, radius_m=1.5), seed=8)
    opts = HorizonOptions(delay_s=0.1)
    carried = replay(log, filter_name, "horizon", TUNING, init="truth", strategy_options=opts)
    monkeypatch.setattr(OutputPredictor, "_anchor_steps", lambda self, head: 1)
    fresh = replay(log, filter_name, "horizon", TUNING, init="truth", strategy_options=opts)
    var = [c for c in carried.states.columns if c.startswith("var_")]
    a, b = carried.states[var].to_numpy(), fresh.states[var].to_numpy()
    assert carried.stats.updates_applied > 50
    assert np.max(np.abs(a - b) / b) < tol
    np.testing.assert_allclose(carried.states.drop(columns=var), fresh.states.drop(columns=var), atol=1e-12)
