"""The package's layout keeps DESIGN.md's flow: each subpackage is one stage, a module imports
only its own stage and the stages upstream of it, there are no import cycles, and nothing
imports the command line.

The imports are read from the source (every ``import`` and ``from ... import``, at the top
of a module or inside a function), so a lazy import counts as much as an eager one.
"""

from __future__ import annotations

import ast
import importlib
import warnings
from pathlib import Path

import pytest

from slicerecon._moved import MOVED

PACKAGE = Path(__file__).resolve().parents[1] / "slicerecon"

#: The stages in the order data flows through them (docs/layout.md); a module may import
#: modules of its own stage and of the stages before it.
STAGES = ["base", "mesh", "io", "contours", "morph", "surface", "reconstruct", "measure",
          "data", "batch", "cli"]

#: Top-level modules that are not a subpackage, by stage.
_TOP = {"_moved": "base", "errors": "base", "tolerances": "base",
        "workers": "base", "reconstruct": "reconstruct", "batch": "batch",
        "__main__": "cli"}


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


MODULES = _modules()


def _stage(module: str) -> str:
    parts = module.split(".")
    if len(parts) == 1:
        return "base"  # the package's own __init__
    if len(parts) == 2 and parts[1] in _TOP:
        return _TOP[parts[1]]
    return parts[1]


def _is_package(module: str) -> bool:
    return MODULES[module].name == "__init__.py"


def _imports(module: str) -> set[str]:
    """The package's modules that ``module`` imports, anywhere in its source."""
    tree = ast.parse(MODULES[module].read_text())
    package = module if _is_package(module) else module.rpartition(".")[0]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            # "from pkg import mod" imports the module pkg.mod
            names = [f"{target}.{a.name}" if f"{target}.{a.name}" in MODULES else target
                     for a in node.names]
        else:
            continue
        for name in names:
            while name and name not in MODULES:
                name = name.rpartition(".")[0]
            if name.startswith("slicerecon") and name != module:
                out.add(name)
    return out


GRAPH = {m: _imports(m) for m in MODULES}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_the_reader_sees_every_import():
    """The import reader finds what is there (a check that cannot fail proves nothing)."""
    assert "slicerecon.surface.methods" in GRAPH["slicerecon.reconstruct"]
    assert "slicerecon.errors" in GRAPH["slicerecon.reconstruct"]
    assert any(m.startswith("slicerecon.cli.") for m in GRAPH["slicerecon.cli"])
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_every_module_has_a_stage():
    assert {_stage(m) for m in MODULES} <= set(STAGES)


def test_no_import_cycles():
    assert _cycles(GRAPH) == []


def test_imports_run_downstream_only():
    """A module imports its own stage and the stages before it, never one after it."""
    rank = {s: i for i, s in enumerate(STAGES)}
    upstream = [(m, t) for m, targets in GRAPH.items() for t in targets
                if rank[_stage(t)] > rank[_stage(m)]]
    assert upstream == []


def test_nothing_imports_the_command_line():
    users = sorted(m for m, targets in GRAPH.items()
                   if _stage(m) != "cli" and any(_stage(t) == "cli" for t in targets))
    assert users == []


def test_the_top_level_imports_nothing_heavy():
    """``import slicerecon`` loads the errors alone; the public names load on first use."""
    assert GRAPH["slicerecon"] <= {"slicerecon.errors", "slicerecon._moved"}


@pytest.mark.parametrize("module", sorted(set(MODULES) - {"slicerecon.__main__"}))
def test_every_module_imports(module):
    """(``slicerecon.__main__`` runs the command line when imported: ``python -m slicerecon``.)"""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        importlib.import_module(module)


def test_public_names_load_on_first_use():
    import slicerecon
    from slicerecon.contours.slices import stack_contours
    from slicerecon.mesh.checks import check_mesh

    assert slicerecon.stack_contours is stack_contours
    assert slicerecon.check_mesh is check_mesh
    for name in slicerecon._LAZY:
        assert getattr(slicerecon, name) is not None
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        slicerecon.nothing  # noqa: B018


@pytest.mark.parametrize("old", sorted(MOVED))
def test_old_flat_paths_import_with_a_deprecation_warning(old):
    """A script written for the flat layout still runs, and is told where things went."""
    import sys

    sys.modules.pop(old, None)
    with pytest.warns(DeprecationWarning, match="has moved to"):
        stand_in = importlib.import_module(old)
    homes = [importlib.import_module(h) for h in MOVED[old]]
    names = [n for h in homes for n in getattr(h, "__all__", ())]
    assert names, f"{old}'s new homes list no public names"
    for n in names:
        assert getattr(stand_in, n) is next(getattr(h, n) for h in homes if hasattr(h, n))
    with pytest.raises(AttributeError, match="moved to"):
        stand_in.no_such_name  # noqa: B018
    sys.modules.pop(old, None)


def test_an_old_path_gives_the_new_objects():
    import warnings

    from slicerecon.mesh.checks import check_mesh
    from slicerecon.measure.accuracy import surface_distance

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        from slicerecon.metrics import check_mesh as old_check, surface_distance as old_sd
    assert old_check is check_mesh and old_sd is surface_distance
