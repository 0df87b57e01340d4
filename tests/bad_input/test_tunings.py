"""Bad tuning values: one error line naming the key and the file, before any work (exit 1)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.bad_input.conftest import assert_one_error
from tests.conftest import sha256_tree

CASES = {
    "accel_density_nan": ("[process]\naccel_noise_density_mps2_per_rthz = nan\n", "accel_noise_density"),
    "gyro_density_inf": ("[process]\ngyro_noise_density_radps_per_rthz = inf\n", "gyro_noise_density"),
    "accel_bias_rw_negative": ("[process]\naccel_bias_rw_mps3_per_rthz = -1.0\n", "accel_bias_rw"),
    "gyro_bias_rw_minus_inf": ("[process]\ngyro_bias_rw_radps2_per_rthz = -inf\n", "gyro_bias_rw"),
    "position_step_var_nan": ("[process]\nposition_step_var_m2 = nan\n", "position_step_var_m2"),
    "velocity_step_var_inf": ("[process]\nvelocity_step_var_m2ps2 = inf\n", "velocity_step_var"),
    "p0_var_negative": ("[initial]\np0_var = [1.0, -1.0]\n", "p0_var[1]"),
    "p0_var_nan": ("[initial]\np0_var = [nan]\n", "p0_var[0]"),
    "x0_nan": ("[initial]\nx0 = [0.0, nan, 0.0]\n", "x0[1]"),
    "x0_inf": ("[initial]\nx0 = [inf]\n", "x0[0]"),
    "lever_arm_inf": ("lever_arm_m = [0.0, inf, 0.0]\n", "lever_arm_m[1]"),
    "lever_arm_two_values": ("lever_arm_m = [0.0, 0.0]\n", "lever_arm_m"),
    "lever_arm_huge": ("lever_arm_m = [1000.0, 0.0, 0.0]\n", "±100 m"),
    "sensor_lever_arm_huge": ('[[sensors]]\ntopic = "/pose"\nlever_arm_m = [0.0, -500.0, 0.0]\n', "±100 m"),
    "zero_sensor_quaternion": ("sensor_rotation_xyzw = [0.0, 0.0, 0.0, 0.0]\n", "|q| = 0"),
    "non_unit_sensor_quaternion": ("sensor_rotation_xyzw = [0.0, 0.0, 0.0, 2.0]\n", "|q| = 2"),
    "nan_sensor_quaternion": ("sensor_rotation_xyzw = [nan, 0.0, 0.0, 1.0]\n", "sensor_rotation_xyzw[0]"),
    "gravity_zero": ("gravity_mps2 = 0.0\n", "gravity_mps2"),
    "gravity_nan": ("gravity_mps2 = nan\n", "gravity_mps2"),
    "position_std_zero": ("[measurement]\nposition_std_m = 0.0\n", "position_std_m"),
    "position_std_huge": ("[measurement]\nposition_std_m = 1e200\n", "position_std_m"),
    "orientation_std_inf": ("[measurement]\norientation_std_rad = inf\n", "orientation_std_rad"),
    "gate_probability_nan": ("[gate]\nprobability = nan\n", "probability"),
    "gate_gap_inf": ("[gate]\nmax_gap_s = inf\n", "max_gap_s"),
    "ukf_alpha_zero": ("ukf_alpha = 0.0\n", "ukf_alpha"),
    "ukf_kappa_nan": ("ukf_kappa = nan\n", "ukf_kappa"),
    "unknown_key": ("[process]\naccel_noise = 1.0\n", "accel_noise"),
    "string_for_number": ('gravity_mps2 = "9.81"\n', "gravity_mps2"),
    "not_toml": ("[process\n", "not valid TOML"),
}


@pytest.mark.parametrize(("body", "key"), list(CASES.values()), ids=list(CASES))
def test_bad_tuning_value_names_key_and_file(
    cli, tiny_bag: Path, tmp_path: Path, body: str, key: str
) -> None:  # type: ignore[no-untyped-def]
    config = tmp_path / "bad_tuning.toml"
    config.write_text(body)
    before = sha256_tree(tiny_bag), sha256_tree(config)
    result = cli(
        "replay", str(tiny_bag), "--filter", "ekf", "--config", str(config), "-o", str(tmp_path / "run")
    )
    assert_one_error(result, 1, key, "bad_tuning.toml")
    assert (sha256_tree(tiny_bag), sha256_tree(config)) == before
    assert not (tmp_path / "run").exists()


def test_missing_config_file_is_named(cli, tiny_bag: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    result = cli(
        "replay",
        str(tiny_bag),
        "--filter",
        "ekf",
        "--config",
        str(tmp_path / "nope.toml"),
        "-o",
        str(tmp_path / "r"),
    )
    assert_one_error(result, 1, "nope.toml", "does not exist")
