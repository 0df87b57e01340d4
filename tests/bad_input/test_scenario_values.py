"""Bad scenario, gain and flight-tuning values: one error line naming the key and the file (exit 1).

Each is refused when the file is read, before anything is flown or written; none may reach
numpy as a traceback (NaN quaternions, negative seeds, an array of 1e11 IMU samples) or fly
something other than what the files say (poses at 100 Hz for ``rate_hz = 1000``, still air
for a wind with no direction).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from estwork.cli import options
from estwork.cli.fly import flight_tuning
from estwork.errors import ConfigError
from estwork.sim import load_scenario
from estwork.sim import params as sim_params
from tests.bad_input.conftest import assert_one_error

HOVER = 'name = "x"\nduration_s = 12.0\nseed = 1\n[reference]\nkind = "hover"\nposition_m = [0.0, 0.0, 1.0]\n'
"""A valid hover scenario; each case appends keys or tables to it."""

SCENARIO_CASES = {
    "controller_gain_nan": ("[controller]\nc_x = nan\n", ["c_x", "finite", "nan"]),
    "controller_gain_inf": ("[controller]\nlambda_z = inf\n", ["lambda_z", "finite", "inf"]),
    "controller_gain_vector_nan": (
        "[controller]\nattitude_gain = [3.0, nan, 0.035]\n",
        ["attitude_gain[1]", "finite"],
    ),
    "seed_negative": ("", ["seed", "-1", "2**63 - 1"]),
    "duration_huge": ("", ["duration_s", "1e+09", "3600"]),
    "duration_two_hours": ("", ["duration_s", "7200", "3600"]),
    "pose_rate_above_imu": ("[pose]\nrate_hz = 1000\n", ["pose.rate_hz", "1000", "imu.rate_hz (100)"]),
    "controller_rate_above_imu": (
        "[controller]\nrate_hz = 1000\n",
        ["controller.rate_hz", "1000", "imu.rate_hz (100)"],
    ),
    "controller_rate_200": ("[controller]\nrate_hz = 200\n", ["controller.rate_hz", "200", "imu.rate_hz"]),
    "controller_rate_1e6": ("[controller]\nrate_hz = 1e6\n", ["controller.rate_hz", "1000000", "must"]),
    "extra_pose_rate_above_imu": (
        '[[extra_poses]]\ntopic = "/gnss"\nrate_hz = 500\n',
        ["extra_poses[0].rate_hz", "500", "imu.rate_hz"],
    ),
    "wind_zero_direction": ("[wind]\nforce_n = 5\ndirection = [0, 0, 0]\n", ["direction", "force_n is 5"]),
    "wind_nan_direction": ("[wind]\ndirection = [nan, 0, 0]\n", ["direction", "finite"]),
    "gust_zero_direction": (
        "[wind]\ngust_force_n = 2\ngust_duration_s = 3\ngust_direction = [0, 0, 0]\n",
        ["gust_direction", "gust_force_n is 2"],
    ),
    "air_zero_direction": (
        "[wind]\nair_speed_mps = 3\nair_direction = [0, 0, 0]\n",
        ["air_direction", "air_speed_mps is 3"],
    ),
}
"""Case: (text added to :data:`HOVER`, needles of the error line)."""


def _scenario(tmp_path: Path, case: str) -> Path:
    extra, _ = SCENARIO_CASES[case]
    text = HOVER + extra
    if case == "seed_negative":
        text = text.replace("seed = 1", "seed = -1")
    elif case == "duration_huge":
        text = text.replace("duration_s = 12.0", "duration_s = 1e9")
    elif case == "duration_two_hours":
        text = text.replace("duration_s = 12.0", "duration_s = 7200")
    path = tmp_path / f"{case}.toml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("case", list(SCENARIO_CASES))
@pytest.mark.parametrize("command", ["simulate", "fly"])
def test_a_scenario_with_an_impossible_value_is_one_error_line(
    cli, tmp_path: Path, case: str, command: str
) -> None:  # type: ignore[no-untyped-def]
    path = _scenario(tmp_path, case)
    out = tmp_path / "out"
    args = ["simulate", str(path), "-o", f"{out}.bag"] if command == "simulate" else ["fly", str(path)]
    if command == "fly":
        args += ["--on-truth", "-o", str(out)]
    line = assert_one_error(cli(*args), 1, str(path), *SCENARIO_CASES[case][1])
    assert "Traceback" not in line
    assert not out.exists() and not Path(f"{out}.bag").exists()


GAIN_CASES = {
    "gain_nan": ("[controller]\nc_x = nan\n", ["c_x", "finite"]),
    "gain_minus_inf": ("[controller]\nyaw_gain = -inf\n", ["yaw_gain", "finite"]),
    "lee_gain_nan": (
        '[controller]\nkind = "lee"\nlee_position_gain = [6.0, 6.0, nan]\n',
        ["lee_position_gain[2]"],
    ),
    "rate_1000": ("[controller]\nrate_hz = 1000\n", ["controller.rate_hz", "1000", "imu.rate_hz (100)"]),
    "rate_200": ("[controller]\nrate_hz = 200\n", ["controller.rate_hz", "200"]),
    "rate_7": ("[controller]\nrate_hz = 7\n", ["controller.rate_hz", "7", "divide"]),
}


@pytest.mark.parametrize("case", list(GAIN_CASES))
def test_a_gain_file_with_an_impossible_value_is_one_error_line_naming_it(
    cli, tmp_path: Path, case: str
) -> None:  # type: ignore[no-untyped-def]
    text, needles = GAIN_CASES[case]
    gains = tmp_path / "gains.toml"
    gains.write_text(text, encoding="utf-8")
    out = tmp_path / "out"
    result = cli(
        "fly", "t3_1_hover", "--on-truth", "--controller", str(gains), "--duration", "10", "-o", str(out)
    )
    assert_one_error(result, 1, str(gains), *needles)
    assert not out.exists()


@pytest.mark.parametrize(
    ("initial", "needles"),
    [
        ("x0 = [0.0, 0.0, 1.5]", ["x0 has 3 values", "needs 9"]),
        ("p0_var = [" + ", ".join(["1.0"] * 20) + "]", ["p0_var has 20 values", "needs 9"]),
        ("x0 = [0, 0, 1, 0, 0, 0, 0, 0, 0]\np0_var = [1.0, 1.0]", ["p0_var has 2 values"]),
    ],
    ids=["short_x0", "long_p0_var", "short_p0_var_beside_x0"],
)
def test_a_flight_tuning_whose_initial_state_does_not_fit_the_filter_is_refused_as_replay_does(  # type: ignore[no-untyped-def]
    cli, tmp_path: Path, initial: str, needles: list[str]
) -> None:
    config = tmp_path / "tuning.toml"
    config.write_text(f"[initial]\n{initial}\n", encoding="utf-8")
    out = tmp_path / "out"
    result = cli(
        "fly", "t3_1_hover", "--filter", "ekf", "--config", str(config), "--duration", "10", "-o", str(out)
    )
    assert_one_error(result, 1, str(config), *needles)
    assert not out.exists()


def test_a_flight_tuning_keeps_a_p0_var_of_the_right_length_and_fills_only_x0(tmp_path: Path) -> None:
    config = tmp_path / "tuning.toml"
    p0 = tuple(float(i + 1) for i in range(9))
    config.write_text(f"[initial]\np0_var = {list(p0)}\n", encoding="utf-8")
    tuning = flight_tuning(load_scenario("t3_1_hover"), "ekf", config)
    assert tuning.initial.p0_var == p0
    assert len(tuning.initial.x0) == 9


def test_a_flight_tuning_check_names_the_file_in_the_library_call_too(tmp_path: Path) -> None:
    config = tmp_path / "tuning.toml"
    config.write_text("[initial]\nx0 = [0.0, 0.0, 1.5]\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"tuning\.toml.*x0 has 3 values"):
        flight_tuning(load_scenario("t3_1_hover"), "ekf", config)


def test_seeds_past_the_largest_seed_are_one_error_line(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "out"
    result = cli(
        "fly", "t3_1_hover", "--on-truth", "--seed", str(options.MAX_SEED), "--seeds", "2",
        "--duration", "10", "-o", str(out),
    )  # fmt: skip
    assert_one_error(result, 1, "--seeds 2", "2**63 - 1")
    assert not out.exists()


@pytest.mark.parametrize(
    "extra",
    [
        "[pose]\nrate_hz = 50\n",
        "[controller]\nrate_hz = 100\n",
        "[controller]\nrate_hz = 25\n",
        "[wind]\nforce_n = 0\ndirection = [0, 0, 0]\n",
        "[wind]\ngust_force_n = 2\ngust_duration_s = 0\ngust_direction = [0, 0, 0]\n",
    ],
    ids=["pose_50", "controller_100", "controller_25", "still_air_no_direction", "gust_without_window"],
)
def test_rates_that_divide_the_imu_rate_and_directions_of_no_force_still_load(
    tmp_path: Path, extra: str
) -> None:
    path = tmp_path / "ok.toml"
    path.write_text(HOVER + extra, encoding="utf-8")
    load_scenario(path)


@pytest.mark.parametrize(("duration_s", "seed"), [(1.0, 0), (3600.0, options.MAX_SEED)])
def test_the_longest_scenario_and_the_largest_seed_still_load(
    tmp_path: Path, duration_s: float, seed: int
) -> None:
    path = tmp_path / "ok.toml"
    path.write_text(f'name = "x"\nduration_s = {duration_s}\nseed = {seed}\n', encoding="utf-8")
    sc = load_scenario(path)
    assert (sc.duration_s, sc.seed) == (duration_s, seed)


def test_the_scenario_limits_are_the_cli_options_limits() -> None:
    assert sim_params.MIN_DURATION_S == options.MIN_SIM_DURATION_S
    assert sim_params.MAX_DURATION_S == options.MAX_SIM_DURATION_S
    assert sim_params.MAX_SEED == options.MAX_SEED
