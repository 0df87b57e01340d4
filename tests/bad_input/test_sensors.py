"""Bad input for several pose sensors: an unknown --pose-topic names those the log has; counts of
--lever-arm / --pose-time-offset that do not pair with --pose-topic give one line."""

from __future__ import annotations

from pathlib import Path

import pytest

from estwork.io import save
from estwork.io.log import with_pose_streams
from estwork.sim.kinematic import SyntheticSpec, pose_stream_from_truth, synthetic_log
from estwork.sim.params import PoseSensorParams
from tests.bad_input.conftest import assert_one_error
from tests.conftest import sha256_tree

GNSS = PoseSensorParams(rate_hz=5.0, delay_s=0.25, position_std_m=0.05, topic="/gnss", position_only=True)


@pytest.fixture(scope="module")
def two_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    log = synthetic_log(SyntheticSpec(duration_s=2.0), seed=3)
    assert log.truth is not None
    log = with_pose_streams(log, [pose_stream_from_truth(log.truth, GNSS, seed=4)])
    return save(log, tmp_path_factory.mktemp("two") / "two.bag", format="ros1")


REPLAY = "replay {bag} --filter eskf -o {tmp}/run --quiet"
CASES = [
    (f"{REPLAY} --pose-topic /pose --pose-topic /nope", 1, ["'/nope'", "/gnss", "/pose"]),
    (
        f"{REPLAY} --pose-topic /pose --pose-topic /gnss --lever-arm 0,0,0",
        1,
        ["1 --lever-arm", "2 --pose-topic"],
    ),
    (
        f"{REPLAY} --pose-topic /pose --lever-arm 0,0,0 --lever-arm 1,0,0",
        1,
        ["2 --lever-arm", "1 --pose-topic"],
    ),
    (
        f"{REPLAY} --pose-topic /pose --pose-topic /gnss --pose-time-offset 0.1",
        1,
        ["1 --pose-time-offset", "2 --pose-topic"],
    ),
    (
        f"{REPLAY} --pose-topic /pose --pose-topic /gnss --pose-time-offset auto --pose-time-offset 0",
        1,
        ["auto", "one pose sensor"],
    ),
    (f"{REPLAY} --pose-topic /pose --pose-topic /pose", 2, ["--pose-topic", "/pose is given twice"]),
    (
        f"{REPLAY} --pose-topic /pose --pose-topic /gnss --backend fast",
        1,
        ["--backend fast", "one pose sensor"],
    ),
    ("replay {bag} --filter eskf -o {tmp}/run --quiet", 1, ["several pose topic candidates", "--pose-topic"]),
]


@pytest.mark.parametrize(("command", "code", "words"), CASES, ids=[c[0].split("--quiet ")[-1] for c in CASES])
def test_bad_sensor_options_say_one_line_and_write_nothing(  # type: ignore[no-untyped-def]
    cli, two_bag: Path, tmp_path: Path, command: str, code: int, words: list[str]
) -> None:
    before = sha256_tree(two_bag)
    args = command.format(bag=two_bag, tmp=tmp_path).split()
    assert_one_error(cli(*args), code, *words)
    assert sha256_tree(two_bag) == before
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("topics", [(), ("/pose", "/gnss")])
def test_a_sensors_table_of_a_topic_the_replay_lacks_is_refused(  # type: ignore[no-untyped-def]
    cli, two_bag: Path, tmp_path: Path, topics: tuple[str, ...]
) -> None:
    """A typo in ``[[sensors]] topic`` was ignored silently: the replay ran with the other noise."""
    config = tmp_path / "typo.toml"
    config.write_text('[[sensors]]\ntopic = "/pse"\nposition_std_m = 0.5\n')
    chosen = [w for t in (topics or ("/pose",)) for w in ("--pose-topic", t)]
    result = cli(
        "replay",
        str(two_bag),
        "--filter",
        "eskf",
        "--config",
        str(config),
        *chosen,
        "-o",
        str(tmp_path / "run"),
    )
    assert_one_error(result, 1, "[[sensors]]", "'/pse'", "'/pose'", "--pose-topic")
    assert not (tmp_path / "run").exists()
