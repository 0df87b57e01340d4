"""Divergence stops with the filter, step and stamp named, keeping the estimates so far."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from estwork.errors import CovarianceError, FilterDivergedError
from estwork.filters import default_tuning, make_filter
from estwork.filters.base import Estimate, Innovation
from estwork.filters.health import HealthLimits, HealthMonitor
from tests.bad_input.conftest import assert_one_error


@pytest.fixture
def monitor() -> HealthMonitor:
    return HealthMonitor(make_filter("ekf", default_tuning("ekf")))


def _estimate(x: np.ndarray, P: np.ndarray | None = None) -> Estimate:
    return Estimate(123, x, np.eye(len(x)) * 1e-2 if P is None else P)


def test_a_healthy_estimate_passes(monitor: HealthMonitor) -> None:
    monitor.check_estimate(_estimate(np.zeros(9)), 0)


@pytest.mark.parametrize(
    ("entry", "value", "needle"),
    [
        (0, np.nan, "state is not finite"),
        (4, np.inf, "state is not finite"),
        (0, 2e7, "|position|"),
        (3, 2e4, "|velocity|"),
        (6, 50.0, "|accel_bias|"),
    ],
)
def test_a_state_out_of_range_is_divergence(
    monitor: HealthMonitor, entry: int, value: float, needle: str
) -> None:
    x = np.zeros(9)
    x[entry] = value
    with pytest.raises(FilterDivergedError, match=r"'ekf' diverged") as info:
        monitor.check_estimate(_estimate(x), 7)
    assert needle in str(info.value)
    assert "t_ns 123" in str(info.value)


def test_a_bad_covariance_is_divergence(monitor: HealthMonitor) -> None:
    P = np.eye(9)
    P[2, 2] = -1.0
    with pytest.raises(FilterDivergedError, match="variance 2 is negative"):
        monitor.check_estimate(_estimate(np.zeros(9), P), 1)
    P = np.eye(9)
    P[0, 0] = np.inf
    with pytest.raises(FilterDivergedError, match="covariance is not finite"):
        monitor.check_estimate(_estimate(np.zeros(9), P), 1)
    P = np.eye(9)
    P[0, 0] = 1e15
    with pytest.raises(FilterDivergedError, match="position variance"):
        monitor.check_estimate(_estimate(np.zeros(9), P), 1)


def test_a_covariance_that_is_not_positive_definite_is_found_by_cholesky(monitor: HealthMonitor) -> None:
    P = np.eye(9)
    P[0, 1] = P[1, 0] = 5.0  # positive diagonal, eigenvalue -4
    monitor.check_estimate(_estimate(np.zeros(9), P), 1)  # between two Cholesky checks
    with pytest.raises(FilterDivergedError, match="not positive definite"):
        monitor.check_estimate(_estimate(np.zeros(9), P), 100)


def test_innovations_outside_the_gate_in_a_row_are_divergence() -> None:
    monitor = HealthMonitor(make_filter("ekf", default_tuning("ekf")), HealthLimits(max_failed_innovations=3))
    bad = Innovation(5, np.ones(3) * 100, np.eye(3), 3e4, True)
    good = Innovation(5, np.zeros(3), np.eye(3), 1.0, True)
    gated = Innovation(5, np.ones(3) * 100, np.eye(3), 3e4, False)
    for inn in (bad, bad, good, bad, gated, bad, bad):
        monitor.check_innovation(inn, 1, 5)
    with pytest.raises(FilterDivergedError, match="3 innovations in a row"):
        monitor.check_innovation(bad, 1, 5)


def test_divergence_is_a_covariance_error() -> None:
    assert issubclass(FilterDivergedError, CovarianceError)


@pytest.mark.parametrize(
    ("filter_name", "body"),
    [
        ("ekf", "[process]\naccel_noise_density_mps2_per_rthz = 1e200\n"),
        ("ekf", "[process]\nposition_step_var_m2 = 1e300\n"),
        ("ekf-nobias", "[process]\nvelocity_step_var_m2ps2 = 1e200\n"),
        ("ukf", "[process]\nposition_step_var_m2 = 1e15\n"),
    ],
)
def test_huge_noise_gives_the_divergence_message_and_a_partial_run(  # type: ignore[no-untyped-def]
    cli, tiny_bag: Path, tmp_path: Path, filter_name: str, body: str
) -> None:
    config = tmp_path / "huge.toml"
    config.write_text(body)
    out = tmp_path / "run"
    result = cli(
        "replay", str(tiny_bag), "--filter", filter_name, "--config", str(config), "-o", str(out), "-q"
    )
    line = assert_one_error(result, 1, f"'{filter_name}'", "t_ns", "step")
    assert "diverged" in line or "not finite" in line
    assert (out / "estimates.parquet").exists()
    assert result.err.count("\n") == 1, result.err  # no numpy warning lines either


def test_a_user_filter_gets_no_ranges_but_still_the_finite_checks() -> None:
    from tests.conftest import exploding_filter

    filt = exploding_filter()
    monitor = HealthMonitor(filt)  # type: ignore[arg-type]
    monitor.check_estimate(_estimate(np.full(6, 1e12)), 1)  # its units are its own
    with pytest.raises(FilterDivergedError, match="'exploder' diverged: the state is not finite"):
        monitor.check_estimate(_estimate(np.full(6, np.nan)), 2)
    ranged = HealthMonitor(filt, ranges=True)  # type: ignore[arg-type]
    with pytest.raises(FilterDivergedError, match=r"\|position\|"):
        ranged.check_estimate(_estimate(np.full(6, 1e12)), 1)


def _block(n: int, steps0: int = 150) -> tuple[list[int], list[int], np.ndarray, np.ndarray]:
    steps = list(range(steps0, steps0 + n))
    return steps, [1000 + k for k in steps], np.zeros((n, 9)), np.tile(np.eye(9) * 1e-2, (n, 1, 1))


def _per_step_error(
    monitor: HealthMonitor, steps: list[int], t_ns: list[int], x: np.ndarray, P: np.ndarray
) -> str:
    for r, k in enumerate(steps):
        try:
            monitor.check_estimate(Estimate(t_ns[r], x[r], P[r]), k)
        except FilterDivergedError as err:
            return str(err)
    return ""


@pytest.mark.parametrize(
    ("row", "what"),
    [
        (50, "non_pd"),  # step 200: a Cholesky step
        (20, "non_pd"),  # step 170: between two Cholesky checks, passes
        (7, "nan_state"),
        (90, "negative_variance"),
        (33, "overflowing_sum"),  # finite entries whose sum overflows: passes (not at a Cholesky step)
        (120, "position"),
    ],
)
def test_a_block_check_names_what_the_per_step_checks_name(
    monitor: HealthMonitor, row: int, what: str
) -> None:
    steps, t_ns, x, P = _block(256)
    if what == "non_pd":
        P[row, 0, 1] = P[row, 1, 0] = 5e-2  # positive diagonal, a negative eigenvalue
        P[row + 100, 0, 1] = P[row + 100, 1, 0] = 5e-2  # a later Cholesky step fails too
    elif what == "nan_state":
        x[row, 4] = np.nan
        x[row + 3, 0] = 2e7
    elif what == "negative_variance":
        P[row, 3, 3] = -1.0
    elif what == "overflowing_sum":
        P[row, 0, 1] = P[row, 1, 0] = 1.7e308
    else:
        x[row, 0:3] = 1e7
    want = _per_step_error(monitor, steps, t_ns, x, P)
    if not want:
        monitor.check_block(steps, t_ns, x, P)
        return
    with pytest.raises(FilterDivergedError) as info:
        monitor.check_block(steps, t_ns, x, P)
    assert str(info.value) == want


def test_a_healthy_block_passes_and_an_empty_one_is_nothing(monitor: HealthMonitor) -> None:
    monitor.check_block(*_block(256))
    monitor.check_block(*_block(0))


def test_a_block_with_a_gap_in_its_steps_finds_the_cholesky_step_after_it(monitor: HealthMonitor) -> None:
    steps, t_ns, x, P = _block(256)
    steps = [k if r < 100 else k + 7 for r, k in enumerate(steps)]  # row 143 is step 300
    P[143, 0, 1] = P[143, 1, 0] = 5e-2
    want = _per_step_error(monitor, steps, t_ns, x, P)
    assert "not positive definite" in want
    with pytest.raises(FilterDivergedError) as info:
        monitor.check_block(steps, t_ns, x, P)
    assert str(info.value) == want
