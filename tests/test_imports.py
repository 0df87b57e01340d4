"""The package graph of estwork has no cycles and follows the layering of STYLE §1.

Every module under ``estwork`` is found by ``pkgutil.walk_packages`` and its source
parsed with ``ast``; each ``import`` or
``from … import`` statement — at module level or inside a function — becomes an edge
between the top-level units of the package: a subpackage (``estwork.io``,
``estwork.sim``, …) or a top-level module (``estwork.conventions``).
"""

from __future__ import annotations

import ast
import pkgutil
from pathlib import Path

import pytest

import estwork

PACKAGE = "estwork"
ROOT = Path(estwork.__file__).parent

# STYLE §1: errors, typing, conventions, config <- io, filters, vehicle <- control <- sim;
# filters <- oosm <- replay <- eval <- report <- cli.  A unit may import only units listed
# as below it; None means unconstrained (the top).
BASE = frozenset({"errors", "typing", "conventions", "config", "outputs", "jit", "lifetime"})
ALLOWED: dict[str, frozenset[str] | None] = {
    "errors": frozenset(),
    "typing": frozenset(),
    "conventions": frozenset({"typing", "errors"}),
    "config": frozenset({"typing", "errors"}),
    "outputs": frozenset({"errors"}),
    "jit": frozenset(),
    "lifetime": frozenset(),
    "io": BASE,
    "filters": BASE,
    "vehicle": BASE,
    "control": BASE | {"vehicle"},
    "sim": BASE | {"io", "filters", "vehicle", "control"},
    "oosm": BASE | {"filters"},
    "replay": BASE | {"io", "filters", "oosm", "outputs"},
    "eval": BASE | {"io", "filters", "oosm", "replay"},
    "report": BASE | {"io", "filters", "oosm", "replay", "eval"},
    "fast": BASE | {"io", "filters", "oosm", "replay"},
    "tune": BASE | {"io", "filters", "oosm", "replay", "eval", "report", "fast"},
    "compare": BASE | {"io", "filters", "oosm", "replay", "eval", "report", "sim", "fast"},
    "cli": None,
    "__main__": None,
}
"""Allowed imports of each unit that exists; checked only for units present in the tree."""

HIGH = ("sim", "control", "replay", "eval", "report", "cli")
"""What the lowest data packages (io, filters, vehicle) must never import."""


def _module_files() -> dict[str, Path]:
    """Every module of the package: dotted name -> source file."""
    mods = {PACKAGE: ROOT / "__init__.py"}
    for info in pkgutil.walk_packages([str(ROOT)], prefix=f"{PACKAGE}."):
        folder = Path(getattr(info.module_finder, "path", ""))
        leaf = info.name.rpartition(".")[2]
        mods[info.name] = folder / leaf / "__init__.py" if info.ispkg else folder / f"{leaf}.py"
    return mods


def _imported_names(module: str, path: Path, *, is_package: bool) -> set[str]:
    """Absolute dotted names of everything ``module`` imports, anywhere in its body."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    here = module if is_package else module.rpartition(".")[0]
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here.split(".")
                base = base[: len(base) - (node.level - 1)]
                stem = ".".join([*base, node.module] if node.module else base)
            else:
                stem = node.module or ""
            names.add(stem)
            names.update(f"{stem}.{alias.name}" for alias in node.names)
    return names


def _unit(name: str) -> str | None:
    """The top-level unit of an estwork dotted name (``estwork.io.bag`` -> ``io``)."""
    parts = name.split(".")
    if parts[0] != PACKAGE or len(parts) < 2:
        return None
    return parts[1]


def package_graph() -> dict[str, set[str]]:
    """Edges between the top-level units of estwork: unit -> units it imports."""
    mods = _module_files()
    units = {u for m in mods if (u := _unit(m)) is not None}
    graph: dict[str, set[str]] = {u: set() for u in units}
    for module, path in mods.items():
        src = _unit(module)
        if src is None:
            continue
        for name in _imported_names(module, path, is_package=path.name == "__init__.py"):
            dst = _unit(name)
            if dst is not None and dst != src and dst in units:
                graph[src].add(dst)
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of the graph as a closed path ``[a, b, …, a]``, or None."""
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return [*stack[stack.index(nxt) :], nxt]
            if nxt not in state and (cycle := visit(nxt)) is not None:
                return cycle
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (cycle := visit(node)) is not None:
            return cycle
    return None


def test_find_cycle_names_a_cycle_and_accepts_a_layered_graph() -> None:
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]


def test_imports_inside_functions_and_relative_imports_are_edges(tmp_path: Path) -> None:
    src = tmp_path / "m.py"
    text = "def f():\n    from estwork.sim import simulate\nfrom ..io import load\n"
    src.write_text(text, encoding="utf-8")
    names = _imported_names("estwork.control.m", src, is_package=False)
    assert {"estwork.sim", "estwork.io", "estwork.io.load"} <= names


def test_no_package_imports_one_that_imports_it_back() -> None:
    cycle = find_cycle(package_graph())
    assert cycle is None, "import cycle between estwork packages: " + " -> ".join(cycle or [])


@pytest.mark.parametrize("low", ["io", "filters", "vehicle"])
def test_data_packages_import_nothing_above_them(low: str) -> None:
    graph = package_graph()
    if low not in graph:
        pytest.skip(f"estwork.{low} does not exist")
    bad = sorted(graph[low] & set(HIGH))
    assert not bad, f"estwork.{low} imports {', '.join(f'estwork.{b}' for b in bad)}"


def test_packages_import_only_the_layers_below_them() -> None:
    graph = package_graph()
    wrong = {
        src: sorted(dsts - allowed)
        for src, dsts in graph.items()
        if (allowed := ALLOWED.get(src)) is not None and dsts - allowed
    }
    assert not wrong, f"imports against the layering of STYLE §1: {wrong}"


def test_every_unit_has_a_place_in_the_layering() -> None:
    unknown = sorted(set(package_graph()) - set(ALLOWED))
    assert not unknown, f"add {unknown} to ALLOWED in tests/test_imports.py (and STYLE §1)"
