"""A checkout copied into a new git repository, for builds that must not touch the original.

``python -m pipeline bench library`` and the test suite's sample builds both rebuild the
sample session from scratch in such a copy (docs/architecture.md §0, reproducible: a
release rebuilds from what is committed, so the copy holds exactly the tracked and unignored
files).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import yaml


def _git(*args: str, cwd: Path) -> str:
    return subprocess.run(
        ["git", *args], cwd=cwd, check=True, capture_output=True, text=True
    ).stdout


def dvc_environment(**extra: str) -> dict[str, str]:
    """This process's environment for a ``dvc`` subprocess: no analytics, and this Python's
    scripts first on ``PATH`` (stages run ``python -m pipeline``); plus ``extra``."""
    path = f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"
    return {**os.environ, "DVC_NO_ANALYTICS": "1", "PATH": path, **extra}


def clone_checkout(
    source: Path, target: Path, edit_params: Callable[[dict], None] | None = None
) -> Path:
    """Copy ``source``'s tracked and unignored files into a new git repo at ``target``.

    Parameters
    ----------
    source
        The checkout (a git work tree).
    target
        A directory that does not exist yet.
    edit_params
        Changes ``params.yaml`` in place before the commit (a smaller sample, say).

    Returns
    -------
    ``target``, holding one commit.
    """
    source, target = Path(source).resolve(), Path(target)
    target.mkdir(parents=True)
    listed = _git("ls-files", "--cached", "--others", "--exclude-standard", cwd=source)
    for name in listed.splitlines():
        if (source / name).is_file():
            (target / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source / name, target / name)
    if edit_params is not None:
        params = yaml.safe_load((target / "params.yaml").read_text())
        edit_params(params)
        (target / "params.yaml").write_text(yaml.safe_dump(params))
    identity = ["-c", "user.name=clone", "-c", "user.email=clone@exemplar.local"]
    _git("init", "-q", cwd=target)
    _git(*identity, "add", "-A", cwd=target)
    _git(*identity, "commit", "-qm", "clone of the checkout", cwd=target)
    return target
