"""Shared fixtures: simulated captures decoded once per test session."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
SHARED_DATA = REPO.parent / "shared" / "data"

# Every (camera, illuminant) of the acceptance matrix, each with its own seed and pose.
CAPTURE_MATRIX = [
    ("Nikon 5100 (NPL)", "D65"),
    ("Nikon 5100 (NPL)", "A"),
    ("Nikon 5100 (NPL)", "FL11"),
    ("Sigma SDMerill (NPL)", "D65"),
    ("Sigma SDMerill (NPL)", "A"),
    ("Sigma SDMerill (NPL)", "FL11"),
]
MEDIA = ("dry_brush", "watercolour", "charcoal")


def run_pipeline(*args: str, cwd: Path = REPO) -> subprocess.CompletedProcess:
    """Run ``python -m pipeline ARGS`` as a user would; capture its output."""
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run(
        [sys.executable, "-m", "pipeline", *map(str, args)],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )


@pytest.fixture(scope="session")
def simulated_matrix(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """Six simulated sheets (2 cameras × D65, A, FL11; tilt up to 25°), decoded.

    Returns the truth folder and the decoded folder.
    """
    from pipeline.simulate.capture import simulate_capture

    root = tmp_path_factory.mktemp("matrix")
    for k, (camera, illuminant) in enumerate(CAPTURE_MATRIX):
        simulate_capture(
            root / "raw",
            medium=MEDIA[k % 3],
            seed=100 + k,
            camera=camera,
            illuminant=illuminant,
            tilt_max_deg=25.0,
        )
    result = run_pipeline("decode", root / "raw", "--out", root / "decoded")
    assert result.returncode == 0, result.stderr
    return root / "raw", root / "decoded"
