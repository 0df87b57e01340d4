"""TOML into frozen dataclasses: valid files load, bad keys are named."""

from __future__ import annotations

import dataclasses
import enum
from pathlib import Path

import pytest

from estwork.config import from_mapping, load_config, to_mapping
from estwork.errors import ConfigError


class Mode(enum.Enum):
    FAST = "fast"
    EXACT = "exact"


@dataclasses.dataclass(frozen=True)
class Noise:
    accel_std_mps2: float
    gyro_std_radps: float = 0.01


@dataclasses.dataclass(frozen=True)
class Tuning:
    name: str
    rate_hz: int
    noise: Noise
    lever_arm_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mode: Mode = Mode.EXACT
    gate: float | None = None

    def __post_init__(self) -> None:
        if self.rate_hz <= 0:
            msg = f"rate_hz must be positive, got {self.rate_hz}"
            raise ValueError(msg)


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "t.toml"
    path.write_text(text)
    return path


def test_a_complete_file_loads_into_frozen_dataclasses(tmp_path: Path) -> None:
    path = _write(
        tmp_path,
        'name = "a"\nrate_hz = 100\nlever_arm_m = [0.1, 0, 2]\nmode = "fast"\n'
        "gate = 9\n[noise]\naccel_std_mps2 = 0.04\n",
    )
    cfg = load_config(path, Tuning)
    assert cfg == Tuning("a", 100, Noise(0.04), (0.1, 0.0, 2.0), Mode.FAST, 9.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.name = "b"  # type: ignore[misc]


def test_unknown_key_is_named_with_its_path_and_file(tmp_path: Path) -> None:
    path = _write(tmp_path, 'name = "a"\nrate_hz = 1\n[noise]\naccel_std_mps2 = 1\naccel_stdd = 2\n')
    with pytest.raises(ConfigError, match=r"'noise\.accel_stdd'.*t\.toml"):
        load_config(path, Tuning)


def test_missing_key_is_named(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"Missing key 'noise\.accel_std_mps2'"):
        load_config(_write(tmp_path, 'name = "a"\nrate_hz = 1\n[noise]\n'), Tuning)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("name = 3\nrate_hz = 1\n[noise]\naccel_std_mps2 = 1\n", "'name' .* must be a string"),
        ('name = "a"\nrate_hz = 1.5\n[noise]\naccel_std_mps2 = 1\n', "'rate_hz' .* integer"),
        (
            'name = "a"\nrate_hz = 1\nlever_arm_m = [1, 2]\n[noise]\naccel_std_mps2 = 1\n',
            "3 elements",
        ),
        ('name = "a"\nrate_hz = 1\nmode = "slow"\n[noise]\naccel_std_mps2 = 1\n', "choose one of"),
        ('name = "a"\nrate_hz = 0\n[noise]\naccel_std_mps2 = 1\n', "rate_hz must be positive"),
        ('name = "a"\nrate_hz = 1\n[noise]\naccel_std_mps2 = true\n', "must be a number"),
    ],
)
def test_mistyped_or_impossible_values_are_errors(tmp_path: Path, text: str, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        load_config(_write(tmp_path, text), Tuning)


def test_invalid_toml_and_missing_file_are_config_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(_write(tmp_path, "name = \n"), Tuning)
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(tmp_path / "nope.toml", Tuning)


def test_to_mapping_round_trips() -> None:
    cfg = Tuning("a", 5, Noise(1.0, 2.0), (1.0, 2.0, 3.0), Mode.FAST, None)
    assert from_mapping(Tuning, {k: v for k, v in to_mapping(cfg).items() if v is not None}) == cfg


def test_dump_toml_quotes_keys_that_are_not_bare_so_they_read_back_as_one_key() -> None:
    import sys

    from estwork.config import dump_toml

    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib

    doc = {
        "params": {"measurement.position_std_m": 0.02, "measurement.position_std_m.scale": 2.0, "log": "a b"},
        "odd key": {"x": 1},
    }
    assert tomllib.loads(dump_toml(doc)) == doc


def test_a_byte_order_mark_reads_and_binary_or_a_folder_is_one_config_error(tmp_path: Path) -> None:
    from estwork.config import read_toml

    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf[process]\naccel_noise_density = 0.1\n")  # as some editors save
    assert read_toml(bom) == {"process": {"accel_noise_density": 0.1}}
    utf16 = tmp_path / "utf16.toml"
    utf16.write_text("[process]\n", encoding="utf-16")
    with pytest.raises(ConfigError, match=r"utf16\.toml.*is not UTF-8 text"):
        read_toml(utf16)
    with pytest.raises(ConfigError, match=r"is a folder; give a TOML file"):
        read_toml(tmp_path)
