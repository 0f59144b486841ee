"""A release folder being written: every file checksummed, then the manifest (§9).

Used by each kind's assembler inside :func:`immutable_release`, so a release appears whole
or not at all, and a released version never changes. The manifest is the one of
docs/formats/library.md: sorted keys, the sha256 of every file, and its own hash over
everything but that field.
"""

from __future__ import annotations

import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from pipeline import __version__
from pipeline.atomic import atomic_dir, dumps_json, write_bytes_atomic
from pipeline.errors import InputError
from pipeline.hashing import sha256_bytes, sha256_tree
from pipeline.library.reader import SCHEMA_VERSION


def next_patch(version: str) -> str:
    """``X.Y.Z`` → ``X.Y.(Z+1)``: the smallest bump a changed release needs.

    >>> next_patch("0.1.9")
    '0.1.10'
    """
    major, minor, patch = version.split(".")[:3]
    return f"{major}.{minor}.{int(patch.split('-')[0].split('+')[0]) + 1}"


@contextmanager
def immutable_release(target: Path) -> Iterator[Path]:
    """Yield a temporary folder to write a release into (docs/architecture.md §0,
    reproducible).

    A new ``target`` (``<root>/<name>/<version>``) appears whole on success. Where that
    version is released already, the new files are compared with it: the same bytes leave
    it as it is; other bytes leave it as it is too and raise, since a released version
    never changes.

    Raises
    ------
    InputError
        ``target`` holds other content than the one just built.
    """
    target = Path(target)
    if not target.exists():
        with atomic_dir(target) as tmp:
            yield tmp
        return
    with tempfile.TemporaryDirectory(prefix=f".{target.name}.check", dir=target.parent) as tmp:
        yield Path(tmp)
        if sha256_tree(Path(tmp)) != sha256_tree(target):
            name, version = target.parent.name, target.name
            raise InputError(
                target,
                f"{name} {version} is already released with other content (releases never change)",
                f"bump {name}'s version in params.yaml (e.g. to {next_patch(version)}) and "
                "run dvc repro again",
            )


class ReleaseFolder:
    """The files of one release under a temporary folder, by relative path."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)
        self.files: dict[str, str] = {}

    def put(self, relative: str, data: bytes) -> None:
        """Write one file (atomically) and record its checksum."""
        write_bytes_atomic(self.root / relative, data)
        self.files[relative] = sha256_bytes(data)

    def record(self, relative: str) -> None:
        """Record the checksum of a file a library wrote in place (a texture)."""
        self.files[relative] = sha256_bytes((self.root / relative).read_bytes())

    def write_manifest(
        self,
        name: str,
        version: str,
        kind: str,
        params: dict,
        sources: list[dict],
        exemplars: list[dict],
        **extra: dict,
    ) -> dict:
        """Write ``library.json`` (with its own hash) and return it."""
        manifest = {
            "schema_version": SCHEMA_VERSION,
            "name": name,
            "version": version,
            "kind": kind,
            "pipeline_version": __version__,
            "params": params,
            "sources": sources,
            "exemplars": exemplars,
            **extra,
            "files": dict(sorted(self.files.items())),
        }
        manifest["manifest_sha256"] = sha256_bytes(dumps_json(manifest).encode())
        write_bytes_atomic(self.root / "library.json", dumps_json(manifest).encode())
        return manifest
