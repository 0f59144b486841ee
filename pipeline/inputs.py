"""Content hashes of a stage's inputs, so unchanged exemplars are not rebuilt
(docs/architecture.md §0, reproducible)."""

from __future__ import annotations

import hashlib
from functools import cache
from pathlib import Path

from pipeline import __version__
from pipeline.atomic import dumps_json, is_hidden
from pipeline.errors import InputError
from pipeline.hashing import sha256_file, sha256_tree


@cache
def code_sha256() -> str:
    """One hash over the source of the whole ``pipeline`` package (paths and bytes).

    Part of :func:`inputs_sha256`: an exemplar kept because its inputs did not change must
    also have been built by this code. Before, only the version string was hashed, so after
    a code change DVC re-ran a stage that then kept every exemplar built by the old code.
    """
    sources = sha256_tree(Path(__file__).resolve().parent, "*.py")
    return hashlib.sha256(dumps_json(sources).encode()).hexdigest()


def inputs_sha256(files: list[Path], params: dict) -> str:
    """One hash over the input files (names and bytes), the params and the pipeline's code."""
    digest = hashlib.sha256()
    for path in files:
        digest.update(f"{path.name}\0{sha256_file(path)}".encode())
    record = {"code": code_sha256(), "params": params, "version": __version__}
    digest.update(dumps_json(record).encode())
    return digest.hexdigest()


def expand_inputs(items: list[str], suffix: str) -> list[Path]:
    """Files named on the command line, folders expanded to their ``*suffix`` files.

    Dot-files in a folder are temporaries of a writer that was stopped, or not the user's.
    A pattern the shell left unexpanded, or a folder without such files, is an InputError.
    """
    paths: list[Path] = []
    for item in map(str, items):
        path = Path(item)
        if any(c in item for c in "*?[") and not path.exists():
            raise InputError(
                path,
                "no file matches this pattern",
                "check the session and the captures prefix of the library in params.yaml",
            )
        if path.is_dir():
            found = sorted(p for p in path.glob(f"*{suffix}") if not is_hidden(p))
            if not found:
                raise InputError(path, f"holds no {suffix} files", "check the folder")
            paths += found
        else:
            paths.append(path)
    return paths
