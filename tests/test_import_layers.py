"""Imports flow one way (docs/architecture.md §1): no two packages of ``pipeline`` import each
other, directly or through others, and the runtime imports nothing from the build side."""

from __future__ import annotations

import ast
from pathlib import Path

PIPELINE = Path(__file__).resolve().parent.parent / "pipeline"

RUNTIME_MAY_IMPORT = {
    "runtime", "library", "geometry", "morphology", "colorimetry", "pigment", "png", "atomic",
}  # fmt: skip
"""What ``pipeline/runtime/`` may use: the library reader and numpy-only helpers."""


def unit_of(path: Path) -> str:
    """The package (or top-level module) of ``pipeline`` a file belongs to."""
    return path.relative_to(PIPELINE).with_suffix("").parts[0]


def imported_units(path: Path) -> set[str]:
    """Packages and top-level modules of ``pipeline`` that ``path`` imports anywhere."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        for name in names:
            parts = name.split(".")
            if parts[0] == "pipeline" and len(parts) > 1:
                if (PIPELINE / parts[1]).is_dir() or (PIPELINE / f"{parts[1]}.py").is_file():
                    found.add(parts[1])
    return found


def import_graph() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for path in PIPELINE.rglob("*.py"):
        unit = unit_of(path)
        graph.setdefault(unit, set()).update(imported_units(path) - {unit})
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one node (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_cycle_finder_finds_a_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_two_packages_import_each_other():
    assert cycles(import_graph()) == []


def test_the_runtime_imports_nothing_from_the_build_side():
    assert import_graph()["runtime"] <= RUNTIME_MAY_IMPORT
