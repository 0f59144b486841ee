"""Every DVC stage depends on the code it runs: else editing one module leaves stale outputs
that ``dvc repro`` calls up to date, and a release no longer follows from its code. Stage
``code`` records each command's source files (:mod:`pipeline.code_fingerprint`); a stage
depends on its command's record."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import yaml

from pipeline.cli import COMMANDS
from pipeline.code_fingerprint import command_files, fingerprint

REPO = Path(__file__).resolve().parent.parent


def _stages() -> dict[str, dict]:
    stages = yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"]
    return {name: stage.get("do", stage) for name, stage in stages.items()}


def stage_command(stage: dict) -> str:
    words = stage["cmd"].split()
    return words[words.index("pipeline") + 1]


def test_every_stage_depends_on_its_commands_code_and_no_source_file():
    stages = _stages()
    recorded = stages.pop("code")["cmd"].split()[6:]  # python -m pipeline code --out DIR ...
    assert len(stages) >= 12
    for name, stage in stages.items():
        command = stage_command(stage)
        assert command in recorded, f"add {command} to the code stage's commands"
        assert f"processed/code/{command}.json" in stage["deps"], name
        assert not [d for d in stage["deps"] if str(d).startswith("pipeline")], name
    assert _stages()["code"]["deps"] == ["pipeline"]


def test_a_command_runs_its_imports_lazy_ones_and_package_data_but_no_other_command():
    mask = command_files("mask")
    # The command module imports its stage inside main(); the stage imports the matte.
    for needed in ("pipeline/masking/stage.py", "pipeline/masking/matte.py", "pipeline/cli.py"):
        assert needed in mask, needed
    assert "pipeline/runtime/brush.py" not in mask
    assert "pipeline/pigment/data/golden_acrylic_KS.csv" in command_files("sample")
    own = {c: f"{m.replace('.', '/')}.py" for c, m in COMMANDS.items()}
    for command in {stage_command(s) for n, s in _stages().items() if n != "code"}:
        others = {f for c, f in own.items() if c != command} & set(command_files(command))
        assert not others, f"{command} runs other commands' modules: {sorted(others)}"


def test_editing_a_module_changes_the_record_of_the_commands_that_import_it(tmp_path):
    shutil.copytree(
        REPO / "pipeline", tmp_path / "pipeline", ignore=shutil.ignore_patterns("__pycache__")
    )
    before = {c: fingerprint(c, tmp_path) for c in ("mask", "release")}
    with open(tmp_path / "pipeline" / "runtime" / "brush.py", "a") as f:
        f.write("\n# an edit\n")
    after = {c: fingerprint(c, tmp_path) for c in ("mask", "release")}
    assert after["mask"] == before["mask"]  # the mask stage does not paint
    assert after["release"] != before["release"]  # the release paints its preview strokes
    changed = [
        f
        for f in after["release"]["files"]
        if after["release"]["files"][f] != before["release"]["files"][f]
    ]
    assert changed == ["pipeline/runtime/brush.py"]


def test_the_code_stage_writes_one_record_per_command(tmp_path):
    out = tmp_path / "code"
    run = subprocess.run(
        [sys.executable, "-m", "pipeline", "code", "--out", str(out), "mask", "sample"],
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    assert run.returncode == 0, run.stderr
    assert sorted(p.name for p in out.iterdir()) == ["mask.json", "sample.json"]
    assert json.loads((out / "mask.json").read_text()) == fingerprint("mask")
    bad = subprocess.run(
        [sys.executable, "-m", "pipeline", "code", "--out", str(out), "paint"],
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and bad.stderr.startswith("error: ") and bad.stderr.count("\n") == 1
    assert sorted(p.name for p in out.iterdir()) == ["mask.json", "sample.json"]  # kept


def test_the_stages_that_read_the_measured_paints_depend_on_them():
    """A stage that reads the paint table names it (through its params path) among its
    deps, so editing the table, or pointing params at another, reruns the stage."""
    stages = _stages()
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    for name in ("sample", "charts"):
        assert "paints" in params[name], name
        assert f"${{{name}.paints}}" in stages[name]["deps"], name
