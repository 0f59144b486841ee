"""Outputs appear whole or not at all, and what a killed writer leaves is swept next run."""

from __future__ import annotations

import subprocess
import sys

from pipeline.progress import sweep_stopped_run
from tests.conftest import REPO


def test_a_folder_killed_mid_write_never_appears_and_is_swept_next_run(tmp_path, capsys):
    killed = (
        "import os, signal\n"
        "from pathlib import Path\n"
        "from pipeline.atomic import atomic_dir, atomic_path\n"
        f"out = Path({str(tmp_path)!r})\n"
        "with atomic_path(out / 'contact_sheet.png') as tmp:\n"
        "    tmp.write_bytes(b'half a sheet')\n"
        "    with atomic_dir(out / 'e01') as folder:\n"
        "        (folder / 'mask.png').write_bytes(b'half an exemplar')\n"
        "        os.kill(os.getpid(), signal.SIGKILL)\n"
    )
    run = subprocess.run([sys.executable, "-c", killed], cwd=REPO)
    assert run.returncode == -9
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left and all(name.startswith(".") for name in left), left  # nothing partial
    sweep_stopped_run(tmp_path, "mask")
    assert list(tmp_path.iterdir()) == []
    said = capsys.readouterr().err
    assert said.count("left by a mask that was stopped part-way") == len(left), said
