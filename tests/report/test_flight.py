"""Flight figures: the wind window comes from the applied force; each plot draws what it says."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest

from estwork.report import flight as ff
from estwork.report.flight_page import FLIGHT_FIGURES, flight_figures

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _flight(n: int = 301, gust: tuple[int, int] | None = (100, 150)) -> pd.DataFrame:
    """A 3 s flight at 100 Hz; the wind acts on rows ``gust[0] .. gust[1] - 1``."""
    t_ns = 1_000_000_000_000 + np.arange(n, dtype=np.int64) * 10_000_000
    rng = np.random.default_rng(1)
    cols: dict[str, np.ndarray] = {}
    for a in "xyz":
        cols[f"p{a}"] = rng.normal(0.0, 0.01, n) + (1.0 if a == "z" else 0.0)
        cols[f"ref_p{a}"] = np.full(n, 1.0 if a == "z" else 0.0)
        cols[f"w{a}"] = rng.normal(0.0, 0.05, n)
        cols[f"f{a}"] = np.zeros(n)
    if gust is not None:
        cols["fx"][gust[0] : gust[1]] = 3.5
    for j in range(1, 7):
        cols[f"w{j}"] = 550.0 + rng.normal(0.0, 5.0, n)
    for c, _, _ in ff.COMMANDS:
        cols[c] = rng.normal(0.0, 0.1, n)
    return pd.DataFrame(cols, index=pd.Index(t_ns, name="t_ns"))


def test_the_disturbance_window_is_where_the_force_acts() -> None:
    assert ff.disturbance_windows(_flight()) == [pytest.approx((1.0, 1.49))]
    assert ff.disturbance_windows(_flight(gust=None)) == []
    open_ended = _flight(gust=(200, 301))
    assert ff.disturbance_windows(open_ended) == [pytest.approx((2.0, 3.0))]


def test_the_position_plot_shades_the_wind_and_draws_reference_truth_and_estimate() -> None:
    flight = _flight()
    est = flight[["px", "py", "pz"]].iloc[1:] + 0.001
    fig, ax = plt.subplots()
    ff.plot_position_vs_reference(ax, flight, axis="y", estimates=est, label="ekf/reprocess")
    labels = ax.get_legend_handles_labels()[1]
    assert labels == ["wind", "reference", "true position", "ekf/reprocess"]
    patch = ax.patches[0]
    span = patch.get_patch_transform().transform(patch.get_path().vertices)[:, 0]
    assert (min(span), max(span)) == pytest.approx((1.0, 1.49))
    np.testing.assert_allclose(ax.lines[1].get_ydata(), flight["py"].to_numpy())
    plt.close(fig)
    with pytest.raises(ValueError, match="axis"):
        ff.plot_position_vs_reference(plt.subplots()[1], flight, axis="w")  # type: ignore[arg-type]
    plt.close("all")


def test_rates_rotors_and_commands_draw_one_line_per_quantity() -> None:
    flight = _flight()
    fig, axes = plt.subplots(3)
    ff.plot_angular_rate(axes[0], flight)
    ff.plot_rotor_speeds(axes[1], flight)
    ff.plot_command(axes[2], flight, column="thrust_n")
    assert len(axes[0].lines) == 4  # ωx ωy ωz ‖ω‖
    np.testing.assert_allclose(
        axes[0].lines[3].get_ydata(), np.linalg.norm(flight[["wx", "wy", "wz"]].to_numpy(), axis=1)
    )
    assert [ln.get_label() for ln in axes[1].lines] == [f"rotor {j}" for j in range(1, 7)]
    assert axes[2].get_ylabel() == "thrust command [N]"
    with pytest.raises(ValueError, match="column"):
        ff.plot_command(axes[2], flight, column="px")
    plt.close(fig)


def test_flight_figures_render_every_figure() -> None:
    figs = flight_figures(_flight(), None, "truth")
    assert [f.name for f in figs] == list(FLIGHT_FIGURES)
    assert all(f.png.startswith(PNG_MAGIC) and len(f.png) > 5000 for f in figs)
