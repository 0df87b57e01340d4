"""A Dask scheduler address is checked before any work, without connecting; an executor that
cannot start leaves no new compare folder behind."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import pytest

from estwork.compare import executor
from estwork.errors import ConfigError
from estwork.outputs import MARKER
from tests.bad_input.conftest import assert_one_error, sha256_tree

# (address, words the one error line must hold)
BAD_ADDRESSES = [
    ("notaurl", ["'notaurl'", "missing port number", "tcp://HOST:8786"]),
    ("http://127.0.0.1:8787", ["'http://'", "dashboard", "tcp://", "tcp://HOST:8786"]),
    ("tcp://127.0.0.1:99999", ["port 99999 is out of range", "1 to 65535", "tcp://HOST:8786"]),
    ("tcp://127.0.0.1:0", ["port 0 is out of range"]),
    ("tcp://127.0.0.1:abc", ["port 'abc' is not a number"]),
    ("tcp://:8786", ["names no host"]),
    ("tcp://::1:8786", ["ipv6 needs brackets"]),
    ("", ["is empty", "tcp://HOST:8786"]),
]

COMMANDS = {
    "compare": "compare {bag} --filters ekf --oosm naive --init truth --executor dask --scheduler {addr} "
    "-o {out}",
    "tune": "tune {bag} --filter ekf --oosm naive --executor dask --scheduler {addr} -o {out}",
}


@pytest.fixture
def no_connection(monkeypatch: pytest.MonkeyPatch) -> None:
    """Any attempt to reach a scheduler fails the test (the check must not connect)."""

    def refuse(*_args: Any) -> Any:
        pytest.fail("the address check connected to a scheduler")

    monkeypatch.setattr(executor, "_dask_client", refuse)


@pytest.mark.usefixtures("no_connection")
@pytest.mark.parametrize("command", sorted(COMMANDS))
@pytest.mark.parametrize(("addr", "needles"), BAD_ADDRESSES, ids=[a or "empty" for a, _ in BAD_ADDRESSES])
def test_a_bad_scheduler_address_is_refused_at_once_in_one_line(
    cli: Any, tiny_bag: Path, tmp_path: Path, command: str, addr: str, needles: list[str]
) -> None:
    out = tmp_path / "out"
    argv = COMMANDS[command].format(bag=tiny_bag, addr="ADDR", out=out).split()
    argv[argv.index("ADDR")] = addr
    before = sha256_tree(tiny_bag)
    start = time.monotonic()
    result = cli(*argv)
    assert time.monotonic() - start < 20  # no 30 s connection timeout
    line = assert_one_error(result, 1, f"--scheduler {addr!r}", *needles)
    assert "ValueError" not in line
    assert not out.exists() and not (tmp_path / "out.partial").exists()
    assert sha256_tree(tiny_bag) == before


@pytest.mark.usefixtures("no_connection")
@pytest.mark.parametrize(
    "addr", ["tcp://127.0.0.1:8786", "127.0.0.1:8786", "tls://scheduler.example:8786", "tcp://[::1]:1"]
)
def test_a_good_scheduler_address_passes_without_connecting(addr: str) -> None:
    executor.check_scheduler(addr)


def test_check_executor_checks_the_address_only_for_dask() -> None:
    with pytest.raises(ConfigError, match="needs --executor dask"):
        executor.check_executor("local", 1, "notaurl")
    with pytest.raises(ConfigError, match="missing port number"):
        executor.check_executor("dask", 1, "notaurl")


def _unreachable(monkeypatch: pytest.MonkeyPatch) -> None:
    """A scheduler that cannot be reached, refused at once (instead of after dask's 30 s timeout)."""

    def unreachable(scheduler: str | None, _workers: int) -> Any:
        msg = f"cannot reach the Dask scheduler at {scheduler!r}: Timed out trying to connect"
        raise ConfigError(msg)

    monkeypatch.setattr(executor, "_dask_client", unreachable)


def test_an_unreachable_scheduler_leaves_no_new_compare_folder(
    cli: Any, tiny_bag: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _unreachable(monkeypatch)
    out = tmp_path / "new" / "deeper" / "cmp"
    argv = COMMANDS["compare"].format(bag=tiny_bag, addr="tcp://127.0.0.1:1", out=out).split()
    assert_one_error(cli(*argv), 1, "cannot reach the Dask scheduler", "tcp://127.0.0.1:1")
    assert not (tmp_path / "new").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_an_unreachable_scheduler_leaves_an_earlier_compare_as_it_was(
    cli: Any, tiny_bag: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "cmp"
    local = f"compare {tiny_bag} --filters ekf --oosm naive --init truth -o {out}".split()
    assert cli(*local).code == 0
    (out / "jobs" / "extra").mkdir()  # anything the earlier run left stays
    before = sha256_tree(out)
    names = sorted(str(p.relative_to(out)) for p in out.rglob("*"))
    _unreachable(monkeypatch)
    argv = COMMANDS["compare"].format(bag=tiny_bag, addr="tcp://127.0.0.1:1", out=out).split()
    argv[argv.index("naive")] = "naive,reprocess"  # a job left to run: the executor must start
    assert_one_error(cli(*argv), 1, "cannot reach the Dask scheduler")
    assert sha256_tree(out) == before
    assert sorted(str(p.relative_to(out)) for p in out.rglob("*")) == names
    assert (out / MARKER).is_file()


@pytest.mark.parametrize("addr", ["inproc://nobody-here", "tls://127.0.0.1:1"])
def test_a_scheduler_that_cannot_be_reached_is_one_line(
    cli: Any, tiny_bag: Path, tmp_path: Path, addr: str
) -> None:
    out = tmp_path / "out"
    argv = COMMANDS["compare"].format(bag=tiny_bag, addr="ADDR", out=out).split()
    argv[argv.index("ADDR")] = addr
    line = assert_one_error(cli(*argv), 1, f"cannot reach the Dask scheduler at {addr!r}", "tcp://HOST:8786")
    assert "Traceback" not in line
    assert not out.exists()
