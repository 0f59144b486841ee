"""Content hashes of a stage's inputs, so unchanged exemplars are not rebuilt (house rule 6)."""

from __future__ import annotations

import hashlib
from pathlib import Path

from pipeline import __version__
from pipeline.atomic import dumps_json


def inputs_sha256(files: list[Path], params: dict) -> str:
    """One hash over the input files (names and bytes), the params and the pipeline version."""
    digest = hashlib.sha256()
    for path in files:
        digest.update(path.name.encode() + b"\0" + hashlib.sha256(path.read_bytes()).digest())
    digest.update(dumps_json({"params": params, "version": __version__}).encode())
    return digest.hexdigest()
