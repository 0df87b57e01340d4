"""The fit's forward differences at the edges: bounds, divergence, values a tuning refuses."""

from __future__ import annotations

import math
from typing import cast

import numpy as np
import pytest

from estwork.filters.tuning import MeasurementTuning, Tuning
from estwork.sim.kinematic import SyntheticSpec, synthetic_log
from estwork.tune import Objective, TuneLog, fit
from estwork.tune.objective import DIVERGED_PENALTY


class _Quadratic:
    """``−log L = ½ Σ c (θ − θ*)²``, diverging (the penalty) beyond ``wall`` in θ₀."""

    names = ("a", "b")

    def __init__(self, wall: float) -> None:
        self.wall = wall
        self.rows: list[object] = []
        self.c = np.array([400.0, 25.0])
        self.opt = np.array([-1.0, 0.5])

    def value(self, theta: np.ndarray) -> float:
        self.rows.append(theta)
        if theta[0] > self.wall:
            return DIVERGED_PENALTY
        return float(0.5 * np.sum(self.c * (theta - self.opt) ** 2))

    def evaluate_many(self, thetas: list[np.ndarray]) -> list[float]:
        return [self.value(np.asarray(t)) for t in thetas]

    def __call__(self, theta: np.ndarray) -> float:
        return self.value(np.asarray(theta))


def test_a_start_against_a_divergence_takes_the_backward_difference() -> None:
    """Started 1e-6 below a wall where the replay diverges: the forward point of θ₀ diverges, the
    gradient comes from the backward one, and the fit reaches the optimum (a penalty in the gradient
    would scale −log L by 1e17 and stop the optimiser at once)."""
    objective = _Quadratic(wall=0.0)
    result = fit(cast(Objective, objective), np.array([-1e-6, 0.0]), profile=False)
    np.testing.assert_allclose(result.theta, objective.opt, atol=2e-3)
    assert result.neg_loglik < 1e-3


def test_a_start_at_the_upper_bound_steps_backward() -> None:
    objective = _Quadratic(wall=math.inf)
    theta0 = np.array([-1.0 - 3.0 * math.log(10.0), 0.5])  # the optimum sits at the upper bound of θ₀
    result = fit(cast(Objective, objective), theta0, bounds_decades=3.0, profile=False)
    assert all(t[0] <= theta0[0] + 3.0 * math.log(10.0) + 1e-12 for t in objective.rows[:3])
    np.testing.assert_allclose(result.theta, objective.opt, atol=2e-3)


def test_a_value_the_tuning_refuses_scores_the_penalty_and_says_why() -> None:
    log = synthetic_log(SyntheticSpec(duration_s=2.0, imu_rate_hz=100.0, pose_rate_hz=10.0), seed=2)
    tuning = Tuning(measurement=MeasurementTuning(stamp_jitter_s=0.5), lever_arm_m=log.meta.p_bs or ())
    objective = Objective([TuneLog("s", log, tuning)], "ekf", "naive", ("stamp_jitter",), init="truth")
    assert objective(np.log([2.0])) == DIVERGED_PENALTY  # σ_t over 1 s: not a tuning
    assert objective.rows[-1]["status"] == "out of range"
    assert objective(np.log([0.5])) < DIVERGED_PENALTY


@pytest.mark.parametrize("h", [1e-5])
def test_forward_differences_of_a_replay_agree_with_central_ones(h: float) -> None:
    log = synthetic_log(SyntheticSpec(duration_s=4.0, imu_rate_hz=100.0, pose_rate_hz=20.0), seed=4)
    tuning = Tuning(
        measurement=MeasurementTuning(use_message_covariance=False), lever_arm_m=log.meta.p_bs or ()
    )
    names = ("accel_noise", "position_std")
    objective = Objective([TuneLog("s", log, tuning)], "ekf", "reprocess", names, init="truth")
    theta = np.log([0.01, 0.02])
    e = np.eye(2)
    f0 = objective(theta)
    forward = np.array([(objective(theta + h * e[i]) - f0) / h for i in range(2)])
    central = np.array(
        [(objective(theta + 1e-3 * e[i]) - objective(theta - 1e-3 * e[i])) / 2e-3 for i in range(2)]
    )
    np.testing.assert_allclose(forward, central, rtol=1e-3)


def test_a_fit_that_ends_on_its_search_bound_says_so() -> None:
    objective = _Quadratic(wall=math.inf)
    theta0 = np.array([-1.0 - 4.0 * math.log(10.0), 0.0])  # the optimum of θ₀ lies a decade past the bound
    result = fit(cast(Objective, objective), theta0, bounds_decades=3.0, profile=False)
    assert result.bound_of("a") == "upper" and result.bound_of("b") == ""
    assert result.theta[0] == pytest.approx(theta0[0] + 3.0 * math.log(10.0))


def test_the_search_is_scaled_by_the_start_curvature_within_a_decade() -> None:
    from estwork.tune.fit import PRECONDITION_RATIO, _preconditioner

    objective = _Quadratic(wall=math.inf)  # curvatures 400 and 25
    theta0 = np.zeros(2)
    s = _preconditioner(cast(Objective, objective), theta0, objective(theta0), 0.1)
    np.testing.assert_allclose(s, [1.0, math.sqrt(25.0 / 400.0)], rtol=1e-9)
    objective.c = np.array([1e6, 1.0])
    s = _preconditioner(cast(Objective, objective), theta0, objective(theta0), 0.1)
    np.testing.assert_allclose(s, [1.0, 1.0 / PRECONDITION_RATIO])
    objective.wall = -1.0  # every point diverges: no scaling
    np.testing.assert_array_equal(_preconditioner(cast(Objective, objective), theta0, 0.0, 0.1), [1.0, 1.0])


def test_an_optimum_within_a_curvature_step_of_its_bound_counts_as_on_it() -> None:
    """Its curvature's points would cross the bound: no ×/÷ factor there, and the value is flagged."""
    objective = _Quadratic(wall=math.inf)
    theta0 = np.array([-1.0 - 3.0 * math.log(10.0) + 0.05, 0.0])  # the optimum 0.05 neper inside the bound
    result = fit(cast(Objective, objective), theta0, bounds_decades=3.0, profile=False)
    assert result.theta[0] == pytest.approx(objective.opt[0], abs=2e-3)
    assert result.bound_of("a") == "upper" and result.bound_of("b") == ""
    far = fit(cast(Objective, _Quadratic(wall=math.inf)), np.array([-1.0 - 2.0, 0.0]), bounds_decades=3.0)
    assert far.bound_of("a") == ""  # an optimum well inside is not
