"""``estwork.io`` imports pandas and the decoders only for the modules that need them."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import estwork
from estwork.io import Log, save

HEAVY = ("numpy", "pandas", "pyarrow", "estwork.io.formats", "estwork.io.bag", "estwork.io.load")


def _loaded_after(code: str) -> list[str]:
    """The :data:`HEAVY` modules in ``sys.modules`` after ``code`` in a fresh interpreter."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(Path(estwork.__file__).resolve().parents[1]), env.get("PYTHONPATH", "")]
    )
    probe = f"{code}\nimport json, sys\nprint(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))"
    proc = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True, env=env)
    loaded: list[str] = json.loads(proc.stdout.strip().splitlines()[-1])
    return loaded


@pytest.mark.parametrize(
    "module", ["estwork.io", "estwork.io.cache", "estwork.io.inventory", "estwork.io.streaminfo"]
)
def test_importing_the_cache_and_inventory_modules_imports_no_pandas(module: str) -> None:
    assert _loaded_after(f"import {module}") == []


def test_the_public_names_import_their_modules_on_first_use() -> None:
    assert {"pandas", "estwork.io.load"} <= set(_loaded_after("from estwork.io import load"))


def test_the_functions_stay_the_package_attributes_when_their_modules_are_imported_first() -> None:
    code = (
        "import estwork.io.load, estwork.io.save, estwork.io.inventory\n"
        "from estwork.io import inventory, load, save\n"
        "import types\n"
        "assert all(isinstance(f, types.FunctionType) for f in (inventory, load, save))\n"
        "assert load.__module__ == 'estwork.io.load' and save.__module__ == 'estwork.io.save'\n"
    )
    assert "estwork.io.load" in _loaded_after(code)


def test_an_unknown_name_is_an_attribute_error() -> None:
    import estwork.io

    with pytest.raises(AttributeError, match="no attribute 'nothing_here'"):
        _ = estwork.io.nothing_here


def test_a_euroc_folder_is_detected_before_any_cache_key(
    flight: Log, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from estwork.io import inventory

    inventory_module = sys.modules["estwork.io.inventory"]  # estwork.io.inventory is the function

    folder = save(flight, tmp_path / "e", format="euroc")

    def fail(*_a: object, **_k: object) -> str:
        msg = "a EuRoC folder was fingerprinted"
        raise AssertionError(msg)

    monkeypatch.setattr(inventory_module, "cache_key", fail)
    inv = inventory(folder)
    assert inv.format == "euroc" and not inv.cacheable
