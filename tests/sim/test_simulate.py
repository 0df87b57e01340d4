"""Scenarios, sensors and the seed controller in closed loop on the true state."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from estwork.cli import main
from estwork.conventions import rotate_batch
from estwork.errors import ConfigError
from estwork.io import load
from estwork.sim import SHIPPED, load_scenario
from estwork.sim.simulate import simulate
from estwork.sim.wind import Wind


@pytest.fixture(scope="module")
def hover() -> object:
    return simulate(replace(load_scenario("t3_1_hover"), duration_s=30.0))


@pytest.fixture(scope="module")
def gust() -> object:
    return simulate(load_scenario("t3_3_gust"))


def _error(result: object) -> tuple[np.ndarray, np.ndarray]:
    f = result.flight  # type: ignore[attr-defined]
    t = (f.index.to_numpy() - f.index[0]) * 1e-9
    e = np.linalg.norm(
        f[["px", "py", "pz"]].to_numpy() - f[["ref_px", "ref_py", "ref_pz"]].to_numpy(), axis=1
    )
    return t, e


def test_every_shipped_scenario_loads() -> None:
    for name in SHIPPED:
        assert load_scenario(name).name == name


def test_controller_on_truth_holds_hover_within_a_centimetre(hover: object) -> None:
    t, e = _error(hover)
    assert np.sqrt(np.mean(e[t >= 10] ** 2)) < 0.01


def test_controller_comes_back_within_5_cm_after_the_gust(gust: object) -> None:
    t, e = _error(gust)
    assert e[(t > 40) & (t < 43)].max() > 0.05  # the gust does push it away
    settled = t[np.flatnonzero(e > 0.05)[-1]] - 40.0
    assert settled < 10.0
    assert e[t > 55].max() < 0.05


def test_pose_is_stamped_at_capture_and_arrives_100_ms_later_at_10_hz(hover: object) -> None:
    pose = hover.log.pose  # type: ignore[attr-defined]
    np.testing.assert_array_equal(pose["t_recv_ns"].to_numpy() - pose.index.to_numpy(), 100_000_000)
    np.testing.assert_array_equal(np.diff(pose.index.to_numpy()), 100_000_000)


def test_the_lever_arm_and_mount_rotation_show_up_in_the_pose() -> None:
    sc = load_scenario("figure8")
    sc = replace(sc, duration_s=12.0, pose=replace(sc.pose, position_std_m=0.0, orientation_std_rad=0.0))
    r = simulate(sc)
    pose, truth = r.log.pose, r.log.truth
    tr = truth.loc[pose.index]
    expected = tr[["px", "py", "pz"]].to_numpy() + rotate_batch(
        tr[["qx", "qy", "qz", "qw"]].to_numpy(), np.tile(sc.pose.p_bs_m, (len(pose), 1))
    )
    np.testing.assert_allclose(pose[["px", "py", "pz"]].to_numpy(), expected, atol=1e-12)
    assert (
        np.linalg.norm(pose[["px", "py", "pz"]].to_numpy() - tr[["px", "py", "pz"]].to_numpy(), axis=1).min()
        > 0.1
    )
    from scipy.spatial.transform import Rotation

    q_bs = Rotation.from_euler("xyz", sc.pose.rpy_bs_rad)
    rel = Rotation.from_quat(tr[["qx", "qy", "qz", "qw"]].to_numpy()).inv() * Rotation.from_quat(
        pose[["qx", "qy", "qz", "qw"]].to_numpy()
    )
    assert np.max((rel * q_bs.inv()).magnitude()) < 1e-9
    assert r.log.meta.p_bs == pytest.approx(sc.pose.p_bs_m)


def test_imu_statistics_match_the_scenario(hover: object) -> None:
    sc = hover.scenario  # type: ignore[attr-defined]
    log = hover.log  # type: ignore[attr-defined]
    t = (log.imu.index.to_numpy() - log.imu.index[0]) * 1e-9
    still = t > 10
    f = log.imu[["ax", "ay", "az"]].to_numpy()[still]
    w = log.imu[["wx", "wy", "wz"]].to_numpy()[still]
    truth = log.truth.loc[log.imu.index[still]]
    # hovering still: the body holds level, f_b ≈ [0, 0, g] + bias, ω ≈ 0 + bias
    err_f = f - np.array([0.0, 0.0, 9.81]) - truth[["bax", "bay", "baz"]].to_numpy()
    err_w = w - truth[["bgx", "bgy", "bgz"]].to_numpy()
    n = len(err_f)
    assert np.all(np.abs(err_f.mean(axis=0)) < 4 * sc.imu.accel_noise_std_mps2 / np.sqrt(n) + 1e-3)
    np.testing.assert_allclose(err_f.std(axis=0), sc.imu.accel_noise_std_mps2, rtol=0.05)
    np.testing.assert_allclose(err_w.std(axis=0), sc.imu.gyro_noise_std_radps, rtol=0.05)
    # the biases are the contest offsets plus a slow drift
    b = truth[["bax", "bay", "baz"]].to_numpy()
    np.testing.assert_allclose(b.mean(axis=0), sc.imu.accel_offset_mps2, atol=0.05)
    q = log.imu[["qx", "qy", "qz", "qw"]].to_numpy()[still]
    from scipy.spatial.transform import Rotation

    tilt = (
        Rotation.from_quat(truth[["qx", "qy", "qz", "qw"]].to_numpy()).inv() * Rotation.from_quat(q)
    ).magnitude()
    # the pseudo-AHRS is off by the accelerometer error's tilt (≈ |b_a,xy| / g ≈ 1.3°)
    assert 0.01 < np.median(tilt) < 0.04


def test_the_same_seed_gives_the_same_log_and_another_seed_another() -> None:
    sc = replace(load_scenario("t3_1_hover"), duration_s=3.0)
    a, b = simulate(sc), simulate(sc)
    c = simulate(replace(sc, seed=sc.seed + 1))
    assert a.log.imu.equals(b.log.imu) and a.log.pose.equals(b.log.pose) and a.log.truth.equals(b.log.truth)
    assert not a.log.imu.equals(c.log.imu)


def test_wind_directions_are_normalised_unless_asked_for_the_2014_variant() -> None:
    sc = load_scenario("t3_2_wind")
    assert np.linalg.norm(Wind(sc.wind).force_w(50.0)) == pytest.approx(2.0)
    old = Wind(replace(sc.wind, normalize_directions=False))
    assert np.linalg.norm(old.force_w(50.0)) == pytest.approx(2.89, abs=0.01)
    assert np.linalg.norm(Wind(sc.wind).force_w(39.9)) == 0.0
    gust = Wind(load_scenario("t3_3_gust").wind)
    assert (
        np.linalg.norm(gust.force_w(41.0)) == pytest.approx(5.0) and np.linalg.norm(gust.force_w(42.0)) == 0.0
    )


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("name = 'x'\nduration_s = 10\n[vehicle]\nmas_kg = 1\n", "Unknown key 'vehicle.mas_kg'"),
        ("name = 'x'\nduration_s = 10\n[vehicle]\nmass_kg = -1.5\n", "mass_kg must be positive"),
        ("name = 'x'\nduration_s = 10\n[imu]\nrate_hz = 0\n", "rate_hz must be positive"),
        ("name = 'x'\nduration_s = 10\n[pose]\nrate_hz = 7\n", "pose.rate_hz (7.0) must divide"),
        ("name = 'x'\nduration_s = 'long'\n", "'duration_s' .* must be a number"),
        ("name = 'x'\n[reference]\nkind = 'loop'\n", "reference kind must be"),
    ],
)
def test_bad_scenarios_name_the_key(tmp_path: Path, text: str, needle: str) -> None:
    import re

    path = tmp_path / "s.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=re.escape(needle) if ".*" not in needle else needle):
        load_scenario(path)


def test_a_missing_scenario_is_a_clear_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "t9_hover", "-o", "x.bag"]) == 1
    assert "neither a shipped scenario" in capsys.readouterr().err


def test_simulate_cli_writes_every_format(tmp_path: Path) -> None:
    for fmt, name in (("ros1", "a.bag"), ("mcap", "b.mcap"), ("euroc", "c"), ("ros2", "d")):
        out = tmp_path / name
        assert main(["simulate", "t3_1_hover", "--duration", "2", "--format", fmt, "-o", str(out), "-q"]) == 0
        log = load(out, cache=False)
        assert len(log.imu) == 200 and len(log.pose) == 20
        assert log.truth is not None and len(log.truth) == 200
        assert log.meta.p_bs == pytest.approx((0.03, -0.07, 0.1))
        assert (log.pose["t_recv_ns"] - log.pose.index == 100_000_000).all()
    assert (tmp_path / "c" / "mav0" / "state_groundtruth_estimate0" / "data.csv").is_file()


def test_the_shipped_datasets_regenerate_to_roundoff() -> None:
    import hashlib
    import sys
    import tempfile

    import tomllib

    root = Path(__file__).resolve().parents[2] / "datasets"
    sys.path.insert(0, str(root))
    try:
        import make_datasets
    finally:
        sys.path.remove(str(root))
    manifest = {d["name"]: d for d in tomllib.loads((root / "manifest.toml").read_text())["dataset"]}
    assert set(manifest) == {"t3_1_hover", "t3_2_wind", "t3_3_gust", "figure8"}
    for _name, entry in manifest.items():
        path = root / str(entry["file"])
        assert path.stat().st_size <= 3_000_000
        assert hashlib.sha256(path.read_bytes()).hexdigest() == entry["sha256"]
    with tempfile.TemporaryDirectory() as tmp:
        path, fresh = make_datasets.generate("t3_3_gust", Path(tmp))
        if fresh["sha256"] != manifest["t3_3_gust"]["sha256"]:  # other BLAS/LLVM rounding: same data
            shipped = root / str(manifest["t3_3_gust"]["file"])
            assert make_datasets.largest_difference(path, shipped) <= make_datasets.ROUNDOFF
            assert make_datasets.largest_difference(path, root / "t3_2_wind.bag") > 1e-3  # not the gust


class _MotorsOff:
    def reset(self) -> None:
        pass

    def command(self, state: object, ref: object, dt_s: float) -> object:
        from estwork.control import Command

        return Command(np.zeros(6), 0.0)


def test_in_free_fall_the_accelerometer_reads_only_its_offset_and_noise() -> None:
    sc = replace(load_scenario("t3_1_hover"), duration_s=2.0)
    r = simulate(sc, controller=_MotorsOff())
    truth = r.log.truth
    # the body falls at g once the rotors have spun down
    t = (truth.index.to_numpy() - truth.index[0]) * 1e-9
    late = t > 1.0
    acc = np.gradient(truth["vz"].to_numpy(), t)[late]
    assert np.allclose(acc[1:-1], -9.81, atol=0.05)
    f = r.log.imu[["ax", "ay", "az"]].to_numpy()[late]
    offset = np.asarray(sc.imu.accel_offset_mps2)
    np.testing.assert_allclose(
        f.mean(axis=0), offset, atol=4 * sc.imu.accel_noise_std_mps2 / np.sqrt(len(f)) + 0.01
    )
    np.testing.assert_allclose(f.std(axis=0), sc.imu.accel_noise_std_mps2, rtol=0.15)
