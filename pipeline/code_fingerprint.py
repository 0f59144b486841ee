"""Which source files each command runs, and their hashes: what a DVC stage depends on for
its code (docs/reproducibility.md).

Stage ``code`` writes ``processed/code/<command>.json`` for every command a stage runs: the
entry point, the registry and the import closure of the command's module (imports inside
functions too), each file with its sha256. A stage depends on its command's file alone, so
editing a module reruns exactly the stages whose commands import it, and ``dvc.lock`` records
one entry per stage for its code instead of one per source file.
"""

from __future__ import annotations

import ast
from pathlib import Path

from pipeline.hashing import sha256_file

PACKAGE_ROOT = Path(__file__).resolve().parent.parent
"""The folder holding the ``pipeline`` package (file names are relative to it)."""


def module_file(name: str, root: Path = PACKAGE_ROOT) -> Path | None:
    """The source file of module ``name`` under ``root`` (a package's ``__init__.py``), or
    None for a module outside it (numpy, the standard library)."""
    path = root.joinpath(*name.split("."))
    for candidate in (path / "__init__.py", path.with_suffix(".py")):
        if candidate.is_file():
            return candidate
    return None


def imported_modules(tree: ast.AST, root: Path = PACKAGE_ROOT) -> set[str]:
    """``pipeline`` modules imported anywhere in ``tree``, lazy imports in functions too
    (``from pipeline.x import y`` counts ``pipeline.x.y`` when that is a module)."""
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] == "pipeline"}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            if node.module.split(".")[0] == "pipeline":
                found.add(node.module)
                found |= {
                    f"{node.module}.{a.name}"
                    for a in node.names
                    if module_file(f"{node.module}.{a.name}", root)
                }
    return found


def closure(modules: set[str], root: Path = PACKAGE_ROOT) -> set[str]:
    """Files (relative to ``root``, ``/``-separated) of ``modules``, their packages (with
    what a package's ``data/`` folder holds) and everything they import, transitively."""
    seen: set[str] = set()
    todo = list(modules)
    while todo:
        name = todo.pop()
        if name in seen or module_file(name, root) is None:
            continue
        seen.add(name)
        parts = name.split(".")
        todo += [".".join(parts[:k]) for k in range(1, len(parts))]
        todo += imported_modules(ast.parse(module_file(name, root).read_text()), root)
    files = {module_file(m, root) for m in seen}
    # Data a package ships beside its code (pipeline/pigment/data/: the measured paints).
    data = {
        p
        for f in files
        if f.name == "__init__.py" and (f.parent / "data").is_dir()
        for p in (f.parent / "data").rglob("*")
        if p.is_file() and not p.name.startswith(".")
    }
    return {f.relative_to(root).as_posix() for f in files | data}


def command_files(command: str, root: Path = PACKAGE_ROOT) -> list[str]:
    """Sorted files ``python -m pipeline COMMAND`` runs: the entry point, the registry and
    the closure of the command's own module."""
    from pipeline.cli import COMMANDS

    return sorted(
        closure({COMMANDS[command], "pipeline", "pipeline.cli", "pipeline.__main__"}, root)
    )


def fingerprint(command: str, root: Path = PACKAGE_ROOT) -> dict:
    """``{"command": command, "files": {file: sha256}}`` of :func:`command_files`."""
    files = command_files(command, root)
    digests = {f: sha256_file(root / f) for f in files}
    return {"command": command, "files": digests}
