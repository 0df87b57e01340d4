"""Bad input to compare, report, demo, tune, calibrate and fly: one line, nothing touched."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from estwork.outputs import MARKER
from tests.bad_input.conftest import assert_one_error, sha256_tree

GRIDS = {
    "unknown.toml": "[process]\nnope_key = [1, 2]\n",
    "empty.toml": "[measurement]\nposition_std_m = []\n",
    "nan.toml": "[measurement]\nposition_std_m = [nan]\n",
    "short_p0.toml": "[initial]\np0_var = [1e-4, 1e-4, 1e-4]\n",
}

# (arguments with {bag} / {tmp} placeholders, exit code, words the one error line must hold)
CASES = [
    ("compare {bag} --filters nope --oosm naive -o {tmp}/c", 2, ["--filters", "unknown filter 'nope'"]),
    ("compare {bag} --filters ekf --oosm nope -o {tmp}/c", 2, ["--oosm", "unknown delay strategy 'nope'"]),
    ("compare {bag} --filters ekf --oosm naive --grid {tmp}/missing.toml -o {tmp}/c", 1, ["missing.toml"]),
    ("compare {bag} --filters ekf --oosm naive --grid {tmp}/unknown.toml -o {tmp}/c", 1, ["nope_key"]),
    (
        "compare {bag} --filters ekf --oosm naive --grid {tmp}/empty.toml -o {tmp}/c",
        1,
        ["empty", "position_std_m"],
    ),
    ("compare {bag} --filters ekf --oosm naive --grid {tmp}/nan.toml -o {tmp}/c", 1, ["finite", "nan"]),
    ("compare {bag} --filters ekf --oosm naive -o {bag}", 1, ["is the input"]),
    (  # checked when planned, before any job runs
        "compare {bag} --filters ekf --oosm naive --config {tmp}/short_p0.toml -o {tmp}/c",
        1,
        ["short_p0.toml", "[initial] p0_var has 3 values", "'ekf' needs 9"],
    ),
    (
        "replay {bag} --filter eskf --config {tmp}/short_p0.toml -o {tmp}/r",
        1,
        ["[initial] p0_var (config:", "short_p0.toml) has 3 values", "'eskf' needs 15"],
    ),
    ("compare {tmp}/missing.bag --filters ekf --oosm naive -o {tmp}/c", 1, ["missing.bag", "does not exist"]),
    ("compare {bag} --filters ekf --oosm naive --jobs 0 -o {tmp}/c", 2, ["--jobs", "[1, 1024]", "'0'"]),
    ("compare {bag} --filters ekf,ekf -o {tmp}/c", 2, ["--filters", "'ekf' twice"]),
    ("compare {bag} {bag} --filters ekf -o {tmp}/c", 1, ["logs lists", "tiny.bag twice"]),
    ("compare {bag} --config a.toml --config ./a.toml -o {tmp}/c", 2, ["--config", "a.toml is given twice"]),
    ("compare {bag} --filters ekf -o {tmp}/c --force", 2, ["estwork compare: error", "arguments: --force"]),
    ("compare {bag} --filters ekf --oosm naive -o {tmp}/foreign", 1, ["did not write", "never replaces"]),
    ("compare {bag} --filters ekf --oosm naive -o {tmp}/t0", 1, ["holds an estwork tune, not a compare"]),
    ("report {tmp}/missing_run -o {tmp}/r", 1, ["missing_run", "does not exist"]),
    ("report {tmp}/foreign -o {tmp}/r", 1, ["foreign", "is not a run folder", "estwork replay LOG"]),
    ("report {tmp}/t0 -o {tmp}/r", 1, ["estwork tune folder, not a run folder", "t0/index.html"]),
    ("report {bag} -o {tmp}/r", 1, ["not a folder"]),
    ("demo -o {tmp}/foreign --force", 1, ["did not write", ".estwork.json"]),
    ("demo -o {tmp}/cmp0 --force", 1, ["cmp0", "`estwork demo` did not write", "summary.json"]),
    ("tune {bag} --filter ekf --oosm naive --params nope -o {tmp}/t", 1, ["--params", "nope"]),
    ("tune {bag} --filter ekf --oosm naive --params= -o {tmp}/t", 1, ["--params", "names no parameter"]),
    ("tune {bag} --filter nope --oosm naive -o {tmp}/t", 2, ["--filter", "unknown filter 'nope'"]),
    ("tune {tmp}/missing.bag --filter ekf --oosm naive -o {tmp}/t", 1, ["missing.bag", "does not exist"]),
    ("tune {bag} --filter ekf --oosm naive -o {bag}", 1, ["is the input"]),
    ("tune {bag} --filter ekf --oosm naive --window-s 0 -o {tmp}/t", 2, ["--window-s", "0"]),
    ("tune {bag} --filter ekf --oosm naive --window-s inf -o {tmp}/t", 2, ["--window-s", "inf"]),
    ("tune {bag} --filter ekf --oosm naive --scheduler tcp://h:1 -o {tmp}/t", 1, ["needs --executor dask"]),
    ("tune {bag} --filter ekf --oosm naive --executor dask --jobs 0 -o {tmp}/t", 2, ["--jobs", "'0'"]),
    ("calibrate {bag} --offset-step 0 -o {tmp}/k", 2, ["--offset-step", "'0'"]),
    ("calibrate {bag} --offset-min nan -o {tmp}/k", 2, ["--offset-min", "nan"]),
    ("calibrate {bag} --calib-window -3 -o {tmp}/k", 2, ["--calib-window", "'-3'"]),
    ("tune {bag} --filter ekf --config {bag} -o {tmp}/t", 1, ["tiny.bag", "is not UTF-8 text"]),
    ("fly {bag} --on-truth -o {tmp}/f", 1, ["tiny.bag", "is not UTF-8 text"]),
    ("compare {bag} --filters ekf --grid {tmp}/foreign -o {tmp}/c", 1, ["foreign", "is a folder"]),
    ("calibrate {tmp}/missing.bag -o {tmp}/k", 1, ["missing.bag", "does not exist"]),
    ("calibrate {bag} --filter nope -o {tmp}/k", 2, ["--filter", "unknown filter 'nope'"]),
    (
        "tune {bag} --filter ekf --pose-time-offset auto -o {tmp}/t",
        2,
        ["--pose-time-offset", "is for estwork replay"],
    ),
    (
        "calibrate {bag} --pose-time-offset auto -o {tmp}/k",
        2,
        ["--pose-time-offset", "is for estwork replay"],
    ),
    ("calibrate {bag} --pose-topic /pose --pose-topic /gnss -o {tmp}/k", 2, ["--pose-topic", "given twice"]),
    (
        "tune {bag} --filter ekf --pose-topic /pose --pose-topic /gnss -o {tmp}/t",
        2,
        ["--pose-topic", "given twice"],
    ),
    ("info {bag} --pose-topic /pose --pose-topic /pose", 2, ["--pose-topic", "given twice"]),
    (
        "calibrate {bag} --offset-min 0.2 --offset-max -0.2 -o {tmp}/k",
        1,
        ["--offset-min 0.2 s", "--offset-max -0.2 s", "range is empty"],
    ),
    ("fly nope_scenario --filter ekf --oosm reprocess -o {tmp}/f", 1, ["nope_scenario", "shipped scenario"]),
    ("fly t3_1_hover --filter nope --oosm reprocess -o {tmp}/f", 2, ["--filter", "unknown filter 'nope'"]),
    ("fly t3_1_hover --filter ekf --oosm nope -o {tmp}/f", 2, ["--oosm", "unknown delay strategy 'nope'"]),
    (
        "fly t3_1_hover --filter ukf --oosm larsen -o {tmp}/f",
        1,
        ["'larsen' needs a filter with linear", "'ukf'"],
    ),
    ("fly t3_1_hover --filter ekf --oosm reprocess --duration nan -o {tmp}/f", 2, ["--duration", "nan"]),
    ("fly t3_1_hover --on-truth --duration 2 -o {tmp}/f", 1, ["2 s flight", "window starts at 10 s"]),
    ("fly --from {bag} --on-truth -o {tmp}/f", 1, ["records no scenario", "SCENARIO"]),
    ("fly t3_1_hover --from {bag} --on-truth -o {tmp}/f", 1, ["not both"]),
    ("fly --on-truth -o {tmp}/f", 1, ["needs a SCENARIO", "--from"]),
    ("fly --from {tmp}/missing_log --on-truth -o {tmp}/f", 1, ["missing_log", "no such"]),
    ("fly t3_1_hover --on-truth --seeds 0 -o {tmp}/f", 2, ["--seeds", "0"]),
]


@pytest.mark.parametrize(("command", "code", "words"), CASES, ids=[c[0].split(" -o")[0] for c in CASES])
def test_a_workbench_command_on_bad_input_says_one_line_and_touches_nothing(  # type: ignore[no-untyped-def]
    cli, tiny_bag: Path, tmp_path: Path, command: str, code: int, words: list[str]
) -> None:
    for name, text in GRIDS.items():
        (tmp_path / name).write_text(text)
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep me")
    tune_folder = tmp_path / "t0"  # another command's folder, as its marker describes it
    tune_folder.mkdir()
    (tune_folder / MARKER).write_text(json.dumps({"kind": "tune", "complete": True}))
    (tune_folder / "index.html").write_text("<html></html>")
    compare_folder = tmp_path / "cmp0"  # a compare the user ran: demo --force must not take it
    compare_folder.mkdir()
    (compare_folder / MARKER).write_text(json.dumps({"kind": "compare", "complete": True}))
    (compare_folder / "results.csv").write_text("job_id\n")
    before_others = sha256_tree(tune_folder), sha256_tree(compare_folder)
    before_bag, before_foreign = sha256_tree(tiny_bag), sha256_tree(foreign)
    args = command.format(bag=tiny_bag, tmp=tmp_path).split()
    result = cli(*args)
    if code == 2:  # argparse: the usage line, then one error line naming the option
        assert result.code == 2, result.err
        lines = [ln for ln in result.err.splitlines() if ": error:" in ln]
        assert len(lines) == 1, result.err
        assert all(w in lines[0] for w in words), lines[0]
    else:
        assert_one_error(result, code, *words)
    assert sha256_tree(tiny_bag) == before_bag
    assert sha256_tree(foreign) == before_foreign
    assert (sha256_tree(tune_folder), sha256_tree(compare_folder)) == before_others
    for out in ("c", "r", "t", "k", "f"):
        assert not (tmp_path / out).exists(), f"{out} was written although the command failed"
