"""``dvc.yaml`` lists every module a stage runs: else editing one leaves stale outputs that
``dvc repro`` calls up to date, and a release no longer follows from its code."""

from __future__ import annotations

import ast
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parent.parent


def _module_file(name: str) -> Path | None:
    path = REPO.joinpath(*name.split("."))
    for candidate in (path / "__init__.py", path.with_suffix(".py")):
        if candidate.is_file():
            return candidate
    return None


def _imports(tree: ast.AST) -> set[str]:
    """``pipeline`` modules imported anywhere in ``tree`` (lazy imports in functions too)."""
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
                    if _module_file(f"{node.module}.{a.name}")
                }
    return found


def _closure(modules: set[str]) -> set[str]:
    """Repo-relative files of ``modules``, their packages and everything they import."""
    seen: set[str] = set()
    todo = list(modules)
    while todo:
        name = todo.pop()
        if name in seen or _module_file(name) is None:
            continue
        seen.add(name)
        parts = name.split(".")
        todo += [".".join(parts[:k]) for k in range(1, len(parts))]
        todo += _imports(ast.parse(_module_file(name).read_text()))
    return {_module_file(m).relative_to(REPO).as_posix() for m in seen}


def needed_code(command: str) -> set[str]:
    """Repo-relative files ``python -m pipeline COMMAND`` runs: the entry point, the
    registry and the closure of the command's own module."""
    from pipeline.cli import COMMANDS

    runs = {COMMANDS[command], "pipeline", "pipeline.cli", "pipeline.__main__"}
    return _closure(runs)


def stage_command(stage: dict) -> str:
    body = stage.get("do", stage)
    words = body["cmd"].split()
    return words[words.index("pipeline") + 1]


def test_every_stage_depends_on_the_code_it_runs():
    stages = yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"]
    missing = {}
    for name, stage in stages.items():
        deps = [str(d).rstrip("/") for d in stage.get("do", stage)["deps"]]
        needed = needed_code(stage_command(stage))
        gaps = sorted(f for f in needed if not any(f == d or f.startswith(d + "/") for d in deps))
        if gaps:
            missing[name] = gaps
    assert len(stages) >= 12 and not missing, f"add to dvc.yaml's deps: {missing}"


def test_a_stage_depends_on_no_other_command():
    """Editing one command's options reruns its stages only: no stage lists a command
    module it does not run (the shared registry ``pipeline/cli.py`` aside)."""
    from pipeline.cli import COMMANDS

    stages = yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"]
    command_files = {_module_file(m).relative_to(REPO).as_posix() for m in COMMANDS.values()}
    for name, stage in stages.items():
        own = _module_file(COMMANDS[stage_command(stage)]).relative_to(REPO).as_posix()
        deps = [str(d).rstrip("/") for d in stage.get("do", stage)["deps"]]
        others = {
            f for f in command_files - {own} if any(f == d or f.startswith(d + "/") for d in deps)
        }
        assert not others, f"{name} depends on other commands: {sorted(others)}"


def test_the_stages_that_read_the_measured_paints_depend_on_them():
    """A stage that reads the paint table names it (through its params path) among its
    deps, so editing the table, or pointing params at another, reruns the stage."""
    stages = yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"]
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    for name in ("sample", "charts"):
        assert "paints" in params[name], name
        stage = stages[name].get("do", stages[name])
        assert f"${{{name}.paints}}" in stage["deps"], name
