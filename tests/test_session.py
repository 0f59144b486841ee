"""An artist's own session, end to end: ``session add``, ``library add``, ``dvc repro``."""

from __future__ import annotations

import json
import re
import subprocess

import numpy as np
import pytest
import yaml
from PIL import Image

from pipeline.checkout import clone_checkout
from pipeline.library import load
from pipeline.session import INK_PATTERN_VALUES, add_entry
from tests.conftest import REAL_SCAN, REPO, dvc, run_pipeline


def test_an_entry_is_added_at_the_end_of_its_section_and_comments_stay(tmp_path):
    params = tmp_path / "params.yaml"
    params.write_text("# top\nsessions:\n  a: {capture: sheet}\n\n# libraries next\nx: 1\n")
    add_entry(params, "sessions", "b", {"capture": "scan"})
    add_entry(params, "libraries", "c", {"session": "b", "version": "0.1.0"})
    text = params.read_text()
    assert text.startswith("# top\nsessions:\n  a: {capture: sheet}\n  b: {capture: scan}\n")
    assert "# libraries next" in text
    assert yaml.safe_load(text)["libraries"] == {"c": {"session": "b", "version": "0.1.0"}}


def test_bad_sessions_and_libraries_are_refused_with_one_line(tmp_path):
    clone = clone_checkout(REPO, tmp_path / "clone")
    cases = [
        (("session", "add", "sample", str(REAL_SCAN)), "this session exists already"),
        (("session", "add", "notes", str(REPO / "README.md")), "not a capture decode reads"),
        (("session", "add", "9x", str(REAL_SCAN)), "not a valid session name"),
        (("library", "add", "b", "--session", "nosuch"), "no such session"),
        (("library", "add", "charcoal", "--session", "sample"), "name is used already"),
        (("library", "add", "b", "--session", "real_scan", "--captures", "zz"), "with 'zz'"),
    ]
    before = (clone / "params.yaml").read_text()
    for args, message in cases:
        result = run_pipeline(*args, cwd=clone)
        assert result.returncode == 2, args
        assert result.stderr.startswith("error: ") and message in result.stderr, result.stderr
        assert len(result.stderr.strip().splitlines()) == 1
    assert (clone / "params.yaml").read_text() == before


def test_a_decorative_library_gets_the_ink_pattern_values_of_the_sample_ones(tmp_path):
    sample = yaml.safe_load((REPO / "params.yaml").read_text())["libraries"]
    for name in ("vine", "scroll", "chain"):
        own = {section: sample[name][section] for section in INK_PATTERN_VALUES}
        assert own == INK_PATTERN_VALUES, name
    clone = clone_checkout(REPO, tmp_path / "clone")
    args = ("library", "add", "ornaments", "--session", "real_scan", "--captures", "brush")
    result = run_pipeline(*args, "--kind", "decorative", "--sdf", cwd=clone)
    assert result.returncode == 0, result.stderr
    entry = yaml.safe_load((clone / "params.yaml").read_text())["libraries"]["ornaments"]
    assert {section: entry[section] for section in INK_PATTERN_VALUES} == INK_PATTERN_VALUES
    assert entry["kind"] == "decorative" and entry["sdf"] is True


def test_a_session_outside_a_dvc_repository_leaves_nothing_behind(tmp_path):
    (tmp_path / "params.yaml").write_text((REPO / "params.yaml").read_text())
    result = run_pipeline("session", "add", "mine", str(REAL_SCAN), cwd=tmp_path)
    assert result.returncode == 2 and "dvc add failed" in result.stderr, result.stderr
    assert not (tmp_path / "raw" / "mine").exists()
    assert (tmp_path / "params.yaml").read_text() == (REPO / "params.yaml").read_text()


def _stages_run(out: str) -> list[str]:
    """The stages a ``dvc repro`` or a ``pipeline repro`` ran, sorted."""
    dvc = [line.split("'")[1] for line in out.splitlines() if "Running stage" in line]
    ours = [m[1] for m in re.finditer(r"^\[[ \d/]+\] (\S+): done in", out, re.M)]
    return sorted(dvc + ours)


def _own(session: str, library: str) -> list[str]:
    """The stages of one session and the library built from it, sorted."""
    stages = [f"decode@{session}"] + [f"{s}@{library}" for s in ("mask", "vectorize")]
    return sorted([*stages, f"precompute@{library}", f"release@{library}"])


NOT_RUN_FROM_README = ("./run demo", "./run test", "./run pipeline serve")
"""README commands this test does not run: the demo and the suite (each a test of its own)
and the server, which runs until stopped (tests/annotation/test_server.py)."""


def readme_commands() -> list[str]:
    """The shell commands of the README's ``sh`` blocks, in order (comments dropped)."""
    commands, inside = [], False
    for line in (REPO / "README.md").read_text().splitlines():
        if line.strip().startswith("```"):
            inside = line.strip() == "```sh"
            continue
        command = line.split("  #")[0].strip()
        if inside and command and not command.startswith("#"):
            commands.append(command)
    return commands


@pytest.mark.slow
@pytest.mark.e2e
def test_the_readme_walk_through_releases_and_paints_a_library(tmp_path):
    """Every command of the README, as written, in a fresh clone (the project's .venv
    linked in, so ``./run`` sets nothing up): a scanned session becomes a released library
    that paints; then a second session builds only its own stages."""
    clone = clone_checkout(REPO, tmp_path / "clone")
    (clone / ".venv").symlink_to(REPO / ".venv")
    commands = [c for c in readme_commands() if not c.startswith(NOT_RUN_FROM_README)]
    assert any("session add" in c for c in commands) and any("render" in c for c in commands)
    outputs = {}
    for command in commands:
        result = subprocess.run(
            ["bash", "-c", command], cwd=clone, capture_output=True, text=True, timeout=900
        )
        assert result.returncode == 0, f"{command}\n{result.stdout}\n{result.stderr}"
        outputs[command] = result.stdout
    assert (clone / "raw" / "my_session.dvc").is_file()  # versioned by dvc add
    repro = next(out for c, out in outputs.items() if "repro release@my_brush" in c)
    assert _stages_run(repro) == sorted(["code", *_own("my_session", "my_brush")])
    assert "up to date" in dvc("status", "release@my_brush", cwd=clone)
    released = load(clone / "processed" / "libraries" / "my_brush" / "0.1.0")
    assert len(released.exemplars) == 20
    # It paints along the path (how it looks is the runtime's matter: tests/runtime/test_brush.py).
    with Image.open(clone / "my.png") as painted:
        ink = np.asarray(painted.convert("L")) < 200
    assert ink.sum() >= 0.5 * 500 * 40, ink.sum()
    report = next(out for c, out in outputs.items() if "eval runtime" in c)
    assert "my_brush" in report

    # A second session: the scan re-encoded at 200 dpi, turned 90°, without a dpi tag. Its
    # resolution comes from the sheet's scale bars; only its own stages run, and its 20
    # strokes are cut out (the later stages are the first library's).
    copy = tmp_path / "turned" / "turned_sheet.png"
    copy.parent.mkdir()
    with Image.open(REAL_SCAN) as scan:
        turned = scan.rotate(90, expand=True)
        turned.resize((turned.width // 2, turned.height // 2), Image.LANCZOS).save(copy)
    added = run_pipeline("session", "add", "turned", str(copy), "--capture", "scan", cwd=clone)
    assert added.returncode == 0, added.stderr
    run_pipeline("library", "add", "turned_brush", "--session", "turned", cwd=clone)
    out = dvc("repro", "mask@turned_brush", cwd=clone)
    assert _stages_run(out) == ["decode@turned", "mask@turned_brush"]
    assert "up to date" in dvc("status", "mask@turned_brush", cwd=clone)
    record = json.loads((clone / "processed/decode/turned/turned_sheet.json").read_text())
    resolution = record["scan_resolution"]
    print(f"\nturned 200-dpi copy: {resolution['px_per_mm'] * 25.4:.1f} dpi from the scale bar")
    assert resolution["source"] == "scale bar" and resolution["stated_px_per_mm"] is None
    assert abs(resolution["px_per_mm"] * 25.4 / 200 - 1) < 0.02
    masks = (clone / "processed" / "mask" / "turned_brush").iterdir()
    assert sum((p / "exemplar.json").is_file() for p in masks) == 20
