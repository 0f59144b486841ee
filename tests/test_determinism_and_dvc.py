"""Reproducibility: the simulator is deterministic; the DVC pipeline runs in a fresh clone."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

import yaml

from pipeline.simulate.capture import simulate_capture
from tests.conftest import REPO


def _hashes(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def test_two_generations_are_byte_identical(tmp_path):
    for name in ("a", "b"):
        simulate_capture(
            tmp_path / name,
            medium="watercolour",
            seed=42,
            illuminant="FL2",
            camera="Sigma SDMerill (NPL)",
        )
    first, second = _hashes(tmp_path / "a"), _hashes(tmp_path / "b")
    assert len(first) == 2 + 2 * 16  # DNG, truth JSON, mask and alpha per exemplar
    assert first == second


def test_another_seed_gives_another_capture(tmp_path):
    a = simulate_capture(tmp_path, medium="charcoal", seed=1)
    b = simulate_capture(tmp_path, medium="charcoal", seed=2)
    assert a.read_bytes() != b.read_bytes()


def _git(*args: str, cwd: Path) -> str:
    return subprocess.run(
        ["git", *args], cwd=cwd, check=True, capture_output=True, text=True
    ).stdout


def test_dvc_repro_in_a_fresh_clone(tmp_path):
    clone = tmp_path / "clone"
    clone.mkdir()
    for name in _git(
        "ls-files", "--cached", "--others", "--exclude-standard", cwd=REPO
    ).splitlines():
        source = REPO / name
        if source.is_file():
            (clone / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, clone / name)
    # One medium (one library) keeps the test short; the stages are the same.
    params = yaml.safe_load((clone / "params.yaml").read_text())
    params["sample"]["media"] = ["charcoal"]
    params["sample"]["decorative_sheets"] = 0
    params["libraries"] = {"charcoal": params["libraries"]["charcoal"]}
    (clone / "params.yaml").write_text(yaml.safe_dump(params))
    _git("init", "-q", cwd=clone)
    _git("-c", "user.name=t", "-c", "user.email=t@t", "add", "-A", cwd=clone)
    _git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "clone", cwd=clone)
    env = {
        **os.environ,
        "DVC_NO_ANALYTICS": "1",
        "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
    }
    dvc = [sys.executable, "-m", "dvc"]
    first = subprocess.run(
        [*dvc, "repro"], cwd=clone, env=env, capture_output=True, text=True, timeout=600
    )
    assert first.returncode == 0, first.stdout + first.stderr
    assert "Running stage 'sample'" in first.stdout and "Running stage 'decode'" in first.stdout
    assert sorted(p.suffix for p in (clone / "processed" / "decode").glob("*.exr")) == [".exr"]
    assert "Running stage 'vectorize@charcoal'" in first.stdout
    vectors = list((clone / "processed" / "vectorize" / "charcoal").glob("*/vector.json"))
    assert len(vectors) == 16
    second = subprocess.run(
        [*dvc, "repro"], cwd=clone, env=env, capture_output=True, text=True, timeout=600
    )
    assert second.returncode == 0, second.stdout + second.stderr
    assert "Running stage" not in second.stdout
    status = subprocess.run([*dvc, "status"], cwd=clone, env=env, capture_output=True, text=True)
    assert "up to date" in status.stdout, status.stdout
