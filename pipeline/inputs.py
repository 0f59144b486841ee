"""Content hashes of a stage's inputs, so unchanged exemplars are not rebuilt (house rule 6)."""

from __future__ import annotations

import hashlib
from pathlib import Path

from pipeline import __version__
from pipeline.atomic import dumps_json
from pipeline.hashing import sha256_file


def inputs_sha256(files: list[Path], params: dict) -> str:
    """One hash over the input files (names and bytes), the params and the pipeline version."""
    digest = hashlib.sha256()
    for path in files:
        digest.update(f"{path.name}\0{sha256_file(path)}".encode())
    digest.update(dumps_json({"params": params, "version": __version__}).encode())
    return digest.hexdigest()
