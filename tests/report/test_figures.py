"""Smoke tests: every figure function draws non-empty artists into an Agg axis."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
from matplotlib.axes import Axes
from scipy.spatial.transform import Rotation

from estwork.eval.consistency import innovation_whiteness
from estwork.report import figures as fig_mod

N = 400
T_NS = 10**18 + np.arange(N, dtype=np.int64) * 10_000_000


def _truth() -> dict[str, np.ndarray]:
    s = np.linspace(0.0, 2 * np.pi, N)
    return {
        "p": np.column_stack([np.sin(s), np.sin(2 * s) / 2, 1.5 + 0.1 * s]),
        "v": np.column_stack([np.cos(s), np.cos(2 * s), 0.1 * np.ones(N)]),
        "q": Rotation.from_euler("z", s[:, None]).as_quat(),
        "ba": np.tile([0.2, 0.1, -0.3], (N, 1)),
        "bg": np.tile([-0.02, 0.008, -0.01], (N, 1)),
    }


def _estimates(truth: dict[str, np.ndarray]) -> pd.DataFrame:
    rng = np.random.default_rng(0)
    q = (Rotation.from_quat(truth["q"]) * Rotation.from_rotvec(rng.normal(0, 0.01, (N, 3)))).as_quat()
    cols: dict[str, np.ndarray] = {}
    for block, names in [("p", "p"), ("v", "v"), ("ba", "ba"), ("bg", "bg")]:
        noisy = truth[block] + rng.normal(0, 0.01, (N, 3))
        for i, a in enumerate("xyz"):
            cols[f"{names}{a}"] = noisy[:, i]
            cols[f"var_{names}{a}"] = np.full(N, 1e-4)
    for i, c in enumerate(["qx", "qy", "qz", "qw"]):
        cols[c] = q[:, i]
    for a in "xyz":
        cols[f"var_th{a}"] = np.full(N, 1e-4)
    cols["nees_pv"] = rng.chisquare(6, N)
    return pd.DataFrame(cols, index=pd.Index(T_NS, name="t_ns"))


def _innovations() -> pd.DataFrame:
    rng = np.random.default_rng(1)
    t = T_NS[::10]
    frame = pd.DataFrame(
        {"t_recv_ns": t + 100_000_000 + rng.integers(0, 5_000_000, len(t)), "lag_ns": 100_000_000},
        index=pd.Index(t, name="t_ns"),
    )
    frame["dim"] = 3
    for i in range(3):
        frame[f"nu_{i}"] = rng.normal(0, 0.01, len(t))
    frame["nis"] = rng.chisquare(3, len(t))
    frame["accepted"] = rng.random(len(t)) > 0.1
    return frame


TRUTH = _truth()
EST = _estimates(TRUTH)
INN = _innovations()
NU = np.random.default_rng(2).normal(size=(200, 3))

FIGURES: dict[str, Callable[[Axes], None]] = {
    "trajectory_xy": lambda ax: fig_mod.plot_trajectory(ax, EST, TRUTH["p"], view="xy", label="eskf"),
    "trajectory_xz": lambda ax: fig_mod.plot_trajectory(ax, EST, TRUTH["p"], view="xz", label="eskf"),
    "position_error": lambda ax: fig_mod.plot_position_error(ax, EST, TRUTH["p"], axis="y", label="ekf"),
    "velocity_error": lambda ax: fig_mod.plot_velocity_error(ax, EST, TRUTH["v"], axis="z", label="ukf"),
    "attitude_angle": lambda ax: fig_mod.plot_attitude_error(ax, EST, TRUTH["q"], label="eskf"),
    "attitude_axis": lambda ax: fig_mod.plot_attitude_error(ax, EST, TRUTH["q"], axis="x", label="eskf"),
    "accel_bias": lambda ax: fig_mod.plot_bias(ax, EST, TRUTH["ba"], kind="accel", axis="x", label="eskf"),
    "gyro_bias": lambda ax: fig_mod.plot_bias(ax, EST, TRUTH["bg"], kind="gyro", axis="z", label="eskf"),
    "nees": lambda ax: fig_mod.plot_nees(
        ax, EST.index, EST["nees_pv"].to_numpy(), dof=6, block="pv", label="ekf"
    ),
    "nis": lambda ax: fig_mod.plot_nis(ax, INN, label="ekf"),
    "innovation_histogram": lambda ax: fig_mod.plot_innovation_histogram(ax, NU, label="ekf"),
    "innovation_acf": lambda ax: fig_mod.plot_innovation_autocorrelation(
        ax, innovation_whiteness(NU, 10), label="ekf"
    ),
    "delay_histogram": lambda ax: fig_mod.plot_delay_histogram(ax, INN, label="ekf"),
}


@pytest.fixture
def ax() -> Iterator[Axes]:
    fig, axis = plt.subplots()
    yield axis
    plt.close(fig)


def _drawn_points(ax: Axes) -> int:
    lines = sum(len(line.get_xdata()) for line in ax.get_lines())
    collections = sum(len(c.get_paths()) for c in ax.collections)
    return lines + collections + len(ax.patches)


@pytest.mark.parametrize("name", list(FIGURES), ids=list(FIGURES))
def test_every_figure_draws_data_with_units_a_title_and_a_legend(name: str, ax: Axes) -> None:
    FIGURES[name](ax)
    assert _drawn_points(ax) > 10
    assert "[" in ax.get_xlabel() and "[" in ax.get_ylabel()
    assert ax.get_title()
    legend = ax.get_legend()
    assert legend is not None and legend.get_texts()
    ax.figure.canvas.draw()  # renders without error


def test_two_runs_on_one_axis_share_one_truth_and_keep_their_colours(ax: Axes) -> None:
    fig_mod.plot_trajectory(ax, EST, TRUTH["p"], label="ekf")
    fig_mod.plot_trajectory(ax, EST, TRUTH["p"], label="ukf")
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels.count("truth") == 1
    colours = {line.get_label(): line.get_color() for line in ax.get_lines()}
    assert colours["ekf"] == fig_mod.filter_color("ekf") != colours["ukf"] == fig_mod.filter_color("ukf")


def test_the_trajectory_title_names_the_truth_only_when_the_axis_shows_it(ax: Axes) -> None:
    fig_mod.plot_trajectory(ax, EST, None, label="ekf")
    assert "truth" not in ax.get_title()
    fig_mod.plot_trajectory(ax, EST, TRUTH["p"], label="ekf online")
    fig_mod.plot_trajectory(ax, EST, None, label="ekf compensated")  # a later curve keeps the truth's title
    assert "vs truth" in ax.get_title()


def test_filter_colours_are_fixed_distinct_and_follow_the_filter_of_a_run_label() -> None:
    builtins = ["ekf", "ukf", "eskf", "ukf-eskf", "ekf-nobias", "ekf-lever"]
    assert len({fig_mod.filter_color(n) for n in builtins}) == len(builtins)
    assert fig_mod.filter_color("eskf/reprocess") == fig_mod.filter_color("eskf")
    assert fig_mod.filter_color("my-filter") == fig_mod.filter_color("my-filter") in fig_mod.PALETTE


def test_plots_refuse_unknown_axes_and_views(ax: Axes) -> None:
    with pytest.raises(ValueError, match="axis must be"):
        fig_mod.plot_position_error(ax, EST, TRUTH["p"], axis="w")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="view must be"):
        fig_mod.plot_trajectory(ax, EST, TRUTH["p"], view="zz")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="no column"):
        fig_mod.plot_position_error(ax, EST.drop(columns=["px"]), TRUTH["p"])
