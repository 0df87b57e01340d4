"""Negative numbers after an option are its value, in every form a user writes them."""

from __future__ import annotations

import pytest

from estwork.cli import build_parser, main


@pytest.mark.parametrize(
    ("words", "lever", "offset"),
    [
        (["--lever-arm", "-0.1,0,0.05"], [(-0.1, 0.0, 0.05)], None),
        (["--lever-arm", "-1e-2,-0.07, 3E-1"], [(-0.01, -0.07, 0.3)], None),
        (["--lever-arm", "-4,3,-5", "--lever-arm", "0,-0.2,0"], [(-4.0, 3.0, -5.0), (0.0, -0.2, 0.0)], None),
        (["--pose-time-offset", "-1e-3"], None, [-0.001]),
        (["--pose-time-offset", "-.135"], None, [-0.135]),
    ],
)
def test_negative_values_are_read_as_values(
    words: list[str], lever: list[tuple[float, ...]] | None, offset: list[float] | None
) -> None:
    args = build_parser(["replay"]).parse_args(["replay", "x.bag", "--filter", "ekf", "-o", "out", *words])
    assert args.lever_arm == lever
    assert args.pose_time_offset == offset


def test_an_option_like_word_is_still_an_unknown_option(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as stop:
        main(["replay", "x.bag", "--filter", "ekf", "-o", "out", "-x1"])
    assert stop.value.code == 2
    assert "unrecognized arguments: -x1" in capsys.readouterr().err
