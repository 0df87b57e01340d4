"""Grid files and job identity: bad input names the key and file; ids follow the inputs."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from estwork.compare import CompareSpec, GridMode, LogSource, expand_jobs, load_grid, parse_grid
from estwork.errors import ConfigError, FilterError, OosmError
from estwork.io import load
from tests.compare.conftest import small_spec


def test_grid_file_gives_values_and_scale_factors_in_file_order(tmp_path: Path) -> None:
    path = tmp_path / "g.toml"
    path.write_text(
        "lever_arm_m = [[0.0, 0.0, 0.0], [0.03, -0.07, 0.1]]\n"
        "[process]\naccel_noise_density_mps2_per_rthz = {scale = [0.5, 1, 2]}\n"
        "[measurement]\nposition_std_m = [0.01, 0.02]\n"
    )
    grid = load_grid(path)
    assert [a.key for a in grid.axes] == [
        "lever_arm_m",
        "process.accel_noise_density_mps2_per_rthz",
        "measurement.position_std_m",
    ]
    assert grid.axes[0].values == ((0.0, 0.0, 0.0), (0.03, -0.07, 0.1))
    assert grid.axes[1].mode is GridMode.SCALE and grid.axes[1].values == (0.5, 1.0, 2.0)
    assert grid.axes[1].column == "process.accel_noise_density_mps2_per_rthz.scale"
    assert len(grid) == 12 and len(list(grid.points())) == 12


@pytest.mark.parametrize(
    ("doc", "match"),
    [
        ({"process": {"accel_noise": [1.0]}}, r"unknown grid key 'process.accel_noise' in 'g.toml'"),
        ({"nonsense": [1.0]}, r"unknown grid key 'nonsense'"),
        ({"measurement": {"position_std_m": []}}, r"'measurement.position_std_m' in 'g.toml': the list is"),
        ({"process": {"accel_noise_density_mps2_per_rthz": {"scale": []}}}, "the list is empty"),
        ({"measurement": {"position_std_m": [0.01, math.nan]}}, "values must be finite"),
        ({"measurement": {"position_std_m": [math.inf]}}, "values must be finite"),
        ({"process": {"accel_noise_density_mps2_per_rthz": {"scale": [1.0, math.inf]}}}, "finite positive"),
        ({"process": {"accel_noise_density_mps2_per_rthz": {"scale": [0.0]}}}, "finite positive"),
        ({"measurement": {"position_std_m": [0.01, 0.01]}}, "repeats a value"),
        ({"measurement": {"position_std_m": 0.01}}, "give a list of values"),
        ({"measurement": {"position_std_m": {"factor": [2.0]}}}, r"must be \{scale"),
        ({"measurement": {"use_message_covariance": {"scale": [2.0]}}}, "only real-valued keys"),
        ({"measurement": {"position_std_m": ["a"]}}, "values must be numbers"),
        ({"gate": {"max_rejections": [1.5]}}, "must be integers"),
        ({"process": [1.0]}, "must be a table of keys"),
        ({}, "names no tuning key"),
    ],
)
def test_bad_grids_are_one_config_error_naming_key_and_file(doc: dict[str, object], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        parse_grid(doc, source="g.toml")


def test_missing_grid_file_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="does not exist"):
        load_grid(tmp_path / "none.toml")


def test_scaling_a_value_the_tuning_leaves_unset_names_the_key(short_bag: Path) -> None:
    # the ekf default (the seed) sets per-step variances and no attitude step variance
    grid = parse_grid({"process": {"attitude_step_var_rad2": {"scale": [2.0]}}}, source="g.toml")
    spec = CompareSpec(logs=(LogSource(short_bag),), filters=("ekf",), strategies=("naive",), grid=grid)
    with pytest.raises(ConfigError, match=r"'process.attitude_step_var_rad2' in 'g.toml' scales a value"):
        expand_jobs(spec, [load(short_bag)])


def test_grid_values_the_tuning_refuses_are_config_errors(short_bag: Path) -> None:
    grid = parse_grid({"measurement": {"position_std_m": [-0.01]}}, source="g.toml")
    spec = CompareSpec(logs=(LogSource(short_bag),), filters=("ekf",), strategies=("naive",), grid=grid)
    with pytest.raises(ConfigError, match=r"g\.toml.*position_std_m"):
        expand_jobs(spec, [load(short_bag)])


def test_unknown_names_and_repeats_are_refused_before_anything_runs(short_bag: Path) -> None:
    src = (LogSource(short_bag),)
    with pytest.raises(FilterError, match="Unknown filter 'ekff'"):
        CompareSpec(logs=src, filters=("ekff",), strategies=("naive",)).validate()
    with pytest.raises(OosmError, match="Unknown delay strategy 'lazy'"):
        CompareSpec(logs=src, filters=("ekf",), strategies=("lazy",)).validate()
    with pytest.raises(ConfigError, match="lists ekf twice"):
        CompareSpec(logs=src, filters=("ekf", "ekf"), strategies=("naive",)).validate()
    with pytest.raises(ConfigError, match="at least one of strategies"):
        CompareSpec(logs=src, filters=("ekf",), strategies=()).validate()


def test_job_ids_follow_the_inputs_and_the_scaled_values(short_bag: Path) -> None:
    spec = small_spec(short_bag)
    jobs = expand_jobs(spec, [load(short_bag)])
    assert len(jobs) == 4 and len({j.job_id for j in jobs}) == 4
    assert all(len(j.job_id) == 16 and int(j.job_id, 16) >= 0 for j in jobs)
    assert [j.job_id for j in jobs] == sorted(j.job_id for j in jobs)
    assert {(j.params["oosm"], j.params["measurement.position_std_m"]) for j in jobs} == {
        ("naive", 0.01),
        ("naive", 0.02),
        ("reprocess", 0.01),
        ("reprocess", 0.02),
    }
    for j in jobs:
        assert j.tuning["measurement"]["position_std_m"] == j.params["measurement.position_std_m"]
        assert j.resolved_tuning().measurement.position_std_m == j.params["measurement.position_std_m"]
    again = expand_jobs(spec, [load(short_bag)])
    assert [j.job_id for j in again] == [j.job_id for j in jobs]
    scaled = parse_grid({"measurement": {"position_std_m": {"scale": [1.0, 2.0]}}}, source="g.toml")
    jobs2 = expand_jobs(
        CompareSpec(spec.logs, ("ekf",), ("naive",), grid=scaled, options=spec.options), [load(short_bag)]
    )
    stds = sorted(j.params["measurement.position_std_m"] for j in jobs2)
    assert stds == [0.01, 0.02]  # the seed's 0.01 m, scaled
    # the same tuning reached by a factor or by a value is the same job
    assert {j.job_id for j in jobs2} == {j.job_id for j in jobs if j.strategy == "naive"}


def test_job_ids_are_the_same_in_another_process(short_bag: Path) -> None:
    jobs = expand_jobs(small_spec(short_bag), [load(short_bag)])
    code = (
        "from pathlib import Path; from estwork.io import load; from estwork.compare import expand_jobs;"
        "from tests.compare.conftest import small_spec;"
        f"p = Path({str(short_bag)!r});"
        "print(' '.join(j.job_id for j in expand_jobs(small_spec(p), [load(p)])))"
    )
    root = Path(__file__).resolve().parents[2]
    env = {"PYTHONPATH": str(root), "PYTHONHASHSEED": "12345", "PATH": "/usr/bin:/bin"}
    env["ESTWORK_CACHE_DIR"] = os.environ.get("ESTWORK_CACHE_DIR", "")
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=root, env=env
    ).stdout.split()
    assert out == [j.job_id for j in jobs]


def test_a_grid_over_a_density_the_default_tuning_sets_by_step_variances_takes_effect(
    short_bag: Path,
) -> None:
    """The ekf's default tuning gives its noise as per-step variances, which override the densities."""
    from estwork.filters.models import kinematic_Q
    from estwork.filters.registry import default_tuning

    base = default_tuning("ekf").process
    assert base.position_step_var_m2 is not None and base.accel_bias_step_var_m2ps4 is not None
    log = load(short_bag)
    spec = small_spec(short_bag)

    def jobs(doc: dict[str, object]) -> list[Any]:
        grid = parse_grid({"process": doc}, source="g.toml")
        return expand_jobs(
            CompareSpec(spec.logs, ("ekf",), ("naive",), grid=grid, options=spec.options), [log]
        )

    dt_s = 0.005
    values = jobs({"accel_noise_density_mps2_per_rthz": [1e-3, 1e-2]})
    small, large = sorted(
        (j.resolved_tuning() for j in values), key=lambda t: t.process.accel_noise_density_mps2_per_rthz
    )
    assert small.process.position_step_var_m2 is None and small.process.velocity_step_var_m2ps2 is None
    q_small, q_large = kinematic_Q(dt_s, small.process), kinematic_Q(dt_s, large.process)
    assert q_large[3, 3] == pytest.approx(100.0 * q_small[3, 3])  # the density now sets the velocity block
    scaled = jobs({"accel_bias_rw_mps3_per_rthz": {"scale": [1.0, 2.0]}})
    one, two = sorted(
        (j.resolved_tuning() for j in scaled), key=lambda t: t.process.accel_bias_rw_mps3_per_rthz
    )
    assert one.process == base  # factor 1 is the tuning the job starts from
    assert two.process.accel_bias_step_var_m2ps4 == pytest.approx(4.0 * base.accel_bias_step_var_m2ps4)
