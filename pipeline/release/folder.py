"""A release folder being written: every file checksummed, then the manifest (§9).

Used by each kind's assembler inside :func:`pipeline.atomic.atomic_dir`, so a release
appears whole or not at all. The manifest is the one of docs/formats/library.md: sorted
keys, the sha256 of every file, and its own hash over everything but that field.
"""

from __future__ import annotations

from pathlib import Path

from pipeline import __version__
from pipeline.atomic import dumps_json, write_bytes_atomic
from pipeline.hashing import sha256_bytes
from pipeline.library.reader import SCHEMA_VERSION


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
