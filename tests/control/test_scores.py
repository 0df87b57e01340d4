"""The contest scores against values computed by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from estwork.control.scores import SEED_SCORES, contest_scores, settling_time


def _flight(errors_m: list[float], rates_radps: list[float], dt_s: float = 1.0) -> tuple[np.ndarray, ...]:
    n = len(errors_m)
    t_ns = 5_000_000_000 + np.arange(n, dtype=np.int64) * round(dt_s * 1e9)
    p_ref = np.tile([1.0, -2.0, 1.0], (n, 1))
    p = p_ref + np.column_stack([np.zeros(n), 0.6 * np.array(errors_m), 0.8 * np.array(errors_m)])
    omega = np.column_stack([0.0 * np.ones(n), np.zeros(n), rates_radps])
    return t_ns, p, p_ref, omega


def test_rms_figures_cover_the_window_from_its_start_to_the_end() -> None:
    # t = 0 … 4 s; window from 2 s: errors 3, 4, 0 -> √(25/3); rates 1, 1, 7 -> √(51/3)
    t_ns, p, p_ref, omega = _flight([100.0, 100.0, 3.0, 4.0, 0.0], [9.0, 9.0, 1.0, 1.0, 7.0])
    s = contest_scores(t_ns, p, p_ref, omega, window_start_s=2.0)
    assert s.position_rms_m == pytest.approx(math.sqrt(25 / 3), rel=1e-12)
    assert s.angular_velocity_rms_radps == pytest.approx(math.sqrt(51 / 3), rel=1e-12)
    assert s.settling_time_s is None


def test_angular_velocity_rms_is_of_the_norm_of_all_three_rates() -> None:
    t_ns, p, p_ref, _ = _flight([0.0, 0.0], [0.0, 0.0])
    omega = np.array([[3.0, 4.0, 0.0], [0.0, 0.0, 12.0]])  # norms 5 and 12
    s = contest_scores(t_ns, p, p_ref, omega, window_start_s=0.0)
    assert s.angular_velocity_rms_radps == pytest.approx(math.sqrt((25 + 144) / 2), rel=1e-12)


def test_settling_time_counts_from_the_onset_to_the_sample_after_the_last_excursion() -> None:
    # onset at 2 s; outside the 0.05 m band at 3 s and again at 5 s, inside from 6 s on -> 4 s
    errors = [0.0, 0.0, 0.01, 0.2, 0.01, 0.06, 0.04, 0.0]
    t_ns, p, p_ref, omega = _flight(errors, [0.0] * 8)
    s = contest_scores(t_ns, p, p_ref, omega, window_start_s=0.0, disturbance_onset_s=2.0)
    assert s.settling_time_s == pytest.approx(4.0)
    assert s.as_dict() == {
        "position_rms_m": s.position_rms_m,
        "angular_velocity_rms_radps": 0.0,
        "settling_time_s": s.settling_time_s,
    }


def test_excursions_before_the_onset_do_not_count_and_none_after_it_gives_zero() -> None:
    t_s = np.arange(6.0)
    assert settling_time(t_s, np.array([1.0, 1.0, 0.0, 0.0, 0.0, 0.0]), 2.0, 0.05) == 0.0


def test_a_flight_that_ends_before_its_disturbance_has_no_settling_time() -> None:
    # a 30 s flight of a scenario whose wind starts at 40 s: no settling time, not "0 s"
    t_ns, p, p_ref, omega = _flight([0.0, 0.2, 0.0, 0.0], [0.0] * 4)
    s = contest_scores(t_ns, p, p_ref, omega, window_start_s=0.0, disturbance_onset_s=40.0)
    assert s.settling_time_s is None
    at_end = contest_scores(t_ns, p, p_ref, omega, window_start_s=0.0, disturbance_onset_s=3.0)
    assert at_end.settling_time_s == 0.0


def test_a_flight_that_ends_outside_the_band_never_settles() -> None:
    t_s = np.arange(4.0)
    assert settling_time(t_s, np.array([0.0, 0.1, 0.0, 0.1]), 1.0, 0.05) == math.inf


def test_band_edge_counts_as_outside() -> None:
    t_s = np.arange(4.0)
    assert settling_time(t_s, np.array([0.0, 0.05, 0.0, 0.0]), 0.0, 0.05) == pytest.approx(2.0)


def test_bad_shapes_and_empty_windows_are_refused() -> None:
    t_ns, p, p_ref, omega = _flight([0.0, 0.0], [0.0, 0.0])
    with pytest.raises(ValueError, match="shape"):
        contest_scores(t_ns, p[:1], p_ref, omega)
    with pytest.raises(ValueError, match="window_start_s"):
        contest_scores(t_ns, p, p_ref, omega, window_start_s=10.0)


def test_seed_scores_are_the_published_figures() -> None:
    assert SEED_SCORES["t3_3_gust"].as_dict() == {
        "position_rms_m": 0.070,
        "angular_velocity_rms_radps": 0.017,
        "settling_time_s": 5.76,
    }


def test_the_summary_of_several_flights_gives_mean_and_worst_and_keeps_a_flight_that_never_settled() -> None:
    from estwork.control.scores import ContestScores, score_summary

    s = score_summary([ContestScores(0.02, 0.03, 2.0), ContestScores(0.04, 0.01, float("inf"))])
    assert s["position_rms_m"] == {"mean": pytest.approx(0.03), "worst": 0.04}
    assert s["angular_velocity_rms_radps"] == {"mean": pytest.approx(0.02), "worst": 0.03}
    assert s["settling_time_s"] == {"mean": float("inf"), "worst": float("inf")}
    still = score_summary([ContestScores(0.02, 0.03, None), ContestScores(0.01, 0.03, None)])
    assert still["settling_time_s"] == {"mean": None, "worst": None}
    stopped = score_summary([ContestScores(0.02, 0.03, None), None])  # one stopped before the window
    assert stopped["position_rms_m"]["worst"] == float("inf")


def test_a_flight_that_never_settles_is_told_from_one_without_a_disturbance() -> None:
    from estwork.report.flight_text import never_settled_text

    errors = [0.0, 0.0, 0.01, 0.2, 0.01, 0.06, 0.04, 0.33]  # outside the band at the last sample
    t_ns, p, p_ref, omega = _flight(errors, [0.0] * 8)
    never = contest_scores(t_ns, p, p_ref, omega, window_start_s=0.0, disturbance_onset_s=2.0)
    assert never.settling_time_s == float("inf") and never.settled is False
    assert never.settling_dict() == {"settled": False, "final_position_error_m": pytest.approx(0.33)}
    still = contest_scores(t_ns, p, p_ref, omega, window_start_s=0.0)
    assert still.settling_time_s is None and still.settled is None
    assert never_settled_text(never.final_position_error_m) == "never (0.33 m off at the end)"
