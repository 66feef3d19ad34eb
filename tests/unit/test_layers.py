"""The core's shape (src/dmp_hfpc): subpackages in layers, read from an AST import graph
(every import outside `if TYPE_CHECKING:`, function-local ones included)."""
from __future__ import annotations

import ast
from graphlib import CycleError, TopologicalSorter
from pathlib import Path

import pytest

CORE = Path(__file__).resolve().parents[2] / "src" / "dmp_hfpc"
# A subpackage imports only from its own layer's rank or below, never from a higher one.
LAYERS = {"geometry": 0, "primitives": 1, "io": 1, "robot": 1, "learning": 2, "control": 2,
          "execution": 3, "sim": 3, "loop": 4, "viz": 4, "experiments": 5}


def _module_name(path: Path) -> str:
    parts = path.relative_to(CORE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set[str]:
    """The dmp_hfpc modules a file imports (a package's __init__ for a name taken from it)."""
    tree = ast.parse(path.read_text())
    skipped = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skipped.update(id(n) for n in ast.walk(node))
    here = _module_name(path).split(".")
    if path.name != "__init__.py":
        here = here[:-1]
    found = set()
    for node in ast.walk(tree):
        if id(node) in skipped:
            continue
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.split(".")[0] == "dmp_hfpc")
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(here[: len(here) - node.level + 1] + ([base] if base else []))
            if base.split(".")[0] != "dmp_hfpc":
                continue
            for alias in node.names:           # `from pkg import module` imports the module
                child = f"{base}.{alias.name}"
                found.add(child if (CORE.parent / (child.replace(".", "/") + ".py")).exists()
                          or (CORE.parent / child.replace(".", "/")).is_dir() else base)
    return found


def _graph() -> set[tuple[str, str]]:
    """(importer, imported) for every import between two core modules."""
    return {(_module_name(path), target) for path in CORE.rglob("*.py") for target in _imports(path)
            if target != _module_name(path)}


def _cycle(edges) -> list[str]:
    """A cycle among the edges, or []."""
    graph: dict[str, set[str]] = {}
    for a, b in edges:
        graph.setdefault(a, set()).add(b)
    try:
        tuple(TopologicalSorter(graph).static_order())
    except CycleError as exc:
        return exc.args[1]
    return []


def _subpackage(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 2 or (len(parts) == 2 and (CORE / parts[1]).is_dir()) else None


def test_there_is_no_import_cycle_between_modules():
    # A package's __init__ re-exports its modules: its arrows to them are not a cycle.
    assert _cycle({(a, b) for a, b in _graph() if not b.startswith(a + ".")}) == []


def test_the_subpackages_are_layers_no_lower_one_imports_a_higher_one():
    arrows = {(_subpackage(a), _subpackage(b)) for a, b in _graph()}
    arrows = {(a, b) for a, b in arrows if a and b and a != b}
    assert set(LAYERS) == {p.name for p in CORE.iterdir() if (p / "__init__.py").exists()}
    upward = sorted((a, b) for a, b in arrows if LAYERS[a] < LAYERS[b])
    assert upward == [], "lower layers import higher ones"
    assert _cycle(arrows) == []


def test_at_most_two_plain_modules_stay_at_the_top():
    top = [p.name for p in CORE.glob("*.py") if p.name != "__init__.py"]
    assert len(top) <= 2, top


@pytest.mark.parametrize("library", ["mujoco"])
def test_only_the_simulator_imports_mujoco(library):
    importers = set()
    for path in CORE.rglob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            if any(n.split(".")[0] == library for n in names):
                importers.add(_module_name(path))
    assert importers and all(_subpackage(m) == "sim" for m in importers), importers


def test_the_plain_top_level_modules_are_below_every_layer():
    # dmp_hfpc.parameters (the schema every layer declares with) imports no subpackage.
    top = {_module_name(p) for p in CORE.glob("*.py") if p.name != "__init__.py"}
    assert sorted((a, b) for a, b in _graph() if a in top and _subpackage(b)) == []
