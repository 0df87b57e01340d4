"""Property tests: any float or string into the option parsers and tunings gives a clean error or
a valid value, never another exception."""

from __future__ import annotations

import argparse
import math

from hypothesis import given, settings
from hypothesis import strategies as st

from estwork.cli.options import finite_float, positive_seconds, seed, vector3
from estwork.config import from_mapping
from estwork.errors import ConfigError
from estwork.filters.tuning import Tuning

ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True)
ANY_TEXT = st.one_of(st.text(), ANY_FLOAT.map(repr), ANY_FLOAT.map(str), st.integers().map(str))


@given(ANY_TEXT)
def test_finite_float_gives_a_value_in_range_or_a_usage_error(text: str) -> None:
    parse = finite_float("seconds", -10.0, 10.0)
    try:
        value = parse(text)
    except argparse.ArgumentTypeError as err:
        message = str(err)
    else:
        message = ""
        assert math.isfinite(value)
        assert -10.0 <= value <= 10.0
    assert not message or repr(text) in message


@given(ANY_TEXT)
def test_positive_seconds_never_gives_zero_or_non_finite(text: str) -> None:
    try:
        value = positive_seconds(0.5, 3600.0)(text)
    except argparse.ArgumentTypeError:
        return
    assert 0.5 <= value <= 3600.0


@given(st.lists(ANY_TEXT, min_size=0, max_size=5).map(",".join))
def test_vector3_gives_three_finite_values_or_a_usage_error(text: str) -> None:
    try:
        values = vector3()(text)
    except argparse.ArgumentTypeError:
        return
    assert len(values) == 3
    assert all(math.isfinite(v) and abs(v) <= 100.0 for v in values)


@given(ANY_TEXT)
def test_seed_is_a_non_negative_integer_or_a_usage_error(text: str) -> None:
    try:
        value = seed(text)
    except argparse.ArgumentTypeError:
        return
    assert 0 <= value < 2**63


TUNING_KEYS = st.sampled_from(
    [
        ("process", "accel_noise_density_mps2_per_rthz"),
        ("process", "gyro_bias_rw_radps2_per_rthz"),
        ("process", "position_step_var_m2"),
        ("measurement", "position_std_m"),
        ("measurement", "orientation_std_rad"),
        ("gate", "probability"),
        ("gate", "max_gap_s"),
        (None, "gravity_mps2"),
        (None, "ukf_alpha"),
        (None, "ukf_kappa"),
    ]
)


@settings(max_examples=300)
@given(TUNING_KEYS, ANY_FLOAT)
def test_any_float_in_a_tuning_is_a_config_error_or_a_finite_tuning(
    key: tuple[str | None, str], value: float
) -> None:
    table, name = key
    doc = {table: {name: value}} if table else {name: value}
    try:
        tuning = from_mapping(Tuning, doc, source="t.toml")
    except ConfigError as err:
        message = str(err)
    else:
        message = ""
    if message:
        assert name in message
        assert "t.toml" in message
        return
    got = getattr(getattr(tuning, table), name) if table else getattr(tuning, name)
    assert math.isfinite(got)


@given(st.lists(ANY_FLOAT, min_size=0, max_size=6), st.lists(ANY_FLOAT, min_size=0, max_size=6))
def test_any_vectors_in_a_tuning_are_a_config_error_or_finite(lever: list[float], q: list[float]) -> None:
    try:
        tuning = from_mapping(Tuning, {"lever_arm_m": lever, "sensor_rotation_xyzw": q}, source="t.toml")
    except ConfigError as err:
        message = str(err)
    else:
        message = ""
    if message:
        assert "t.toml" in message
        return
    assert all(math.isfinite(v) for v in (*tuning.lever_arm_m, *tuning.sensor_rotation_xyzw))
    assert all(abs(v) <= 100.0 for v in tuning.lever_arm_m)
    if tuning.sensor_rotation_xyzw:
        assert abs(math.sqrt(sum(v * v for v in tuning.sensor_rotation_xyzw)) - 1.0) <= 1e-3
