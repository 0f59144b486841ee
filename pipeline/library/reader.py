"""Typed, verified, lazily loaded view of a released library (docs/formats/library.md)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from pipeline.errors import InputError
from pipeline.hashing import sha256_bytes, sha256_file

SCHEMA_VERSION = 1
KINDS = ("shape", "decorative", "smear", "smudge", "pigment")


class LibraryError(InputError):
    """A library that cannot be used: tampered, incomplete, or of an unknown schema."""


@dataclass(frozen=True)
class Samples:
    """Spine samples ``t = (x, l, r)`` of one exemplar (§3.5.1), exemplar px."""

    x: np.ndarray
    l: np.ndarray  # noqa: E741 - the dissertation's name for the left outline point
    r: np.ndarray
    u: np.ndarray

    @property
    def thickness(self) -> np.ndarray:
        """Rib length |x − l| + |x − r| per sample (Eq. 3.4)."""
        return np.linalg.norm(self.x - self.l, axis=1) + np.linalg.norm(self.x - self.r, axis=1)


@dataclass
class Exemplar:
    """One exemplar of a library; its arrays load from ``arrays.npz`` on first use."""

    id: str
    record: dict
    path: Path
    _arrays: dict = field(default_factory=dict, repr=False)

    def array(self, name: str) -> np.ndarray:
        """Any array of the exemplar's ``.npz`` by name (``lightness_1``, ``sdf_0``, …)."""
        if name not in self._arrays:
            with np.load(self.path, allow_pickle=False) as npz:
                if name not in npz.files:
                    raise KeyError(f"{self.path}: no array {name!r} (has {', '.join(npz.files)})")
                self._arrays[name] = npz[name]
        return self._arrays[name]

    @cached_property
    def samples(self) -> Samples:
        return Samples(
            self.array("samples_x"),
            self.array("samples_l"),
            self.array("samples_r"),
            self.array("u"),
        )

    @property
    def features(self) -> np.ndarray:
        """``(n, 32)`` matching features per sample (§3.6.1)."""
        return self.array("features")

    @property
    def lightness(self) -> np.ndarray:
        """Paper-relative L* / 100 in [0, 1], float32."""
        return self.array("lightness").astype(np.float32) / 65535.0

    @property
    def alpha(self) -> np.ndarray:
        """Coverage in [0, 1], float32."""
        return self.array("alpha").astype(np.float32) / 65535.0

    @property
    def uv(self) -> np.ndarray:
        """``(H, W, 2)`` u, v (NaN outside the stroke), float32."""
        return self.array("uv").astype(np.float32)

    @property
    def orientation(self) -> np.ndarray:
        """``(H, W, 2)`` unit stroke orientation (§4.4.3), float32."""
        return self.array("orientation").astype(np.float32)

    @cached_property
    def details(self) -> dict:
        """The exemplar's JSON record (``exemplars/<id>.json``; verified with the library).

        For smear and smudge exemplars: ``key_points`` p1…p7, the eight ``polylines`` in
        ``polyline_order``, the ``foreground`` (and ``background``) vectors.
        """
        return json.loads((self.path.parent.parent / self.record["record"]).read_text())

    @property
    def operator(self) -> np.ndarray:
        """Smear: share of background paint; smudge: moved pigment (−1…1); float32."""
        return self.array("operator").astype(np.float32)


@dataclass(frozen=True)
class Library:
    """A verified library: its manifest and exemplars."""

    path: Path
    manifest: dict
    exemplars: tuple[Exemplar, ...]

    @property
    def name(self) -> str:
        return self.manifest["name"]

    @property
    def kind(self) -> str:
        return self.manifest["kind"]

    @property
    def version(self) -> str:
        return self.manifest["version"]

    def pigment_model(self, method: str) -> dict:
        """A pigment library's fitted model (``alpha``, ``rbf`` or ``km``) as stored.

        Raises
        ------
        LibraryError
            Not a pigment library, or no such model in it.
        """
        if self.kind != "pigment":
            raise LibraryError(
                self.path, f"a {self.kind!r} library holds no pigment models", "open a pigment one"
            )
        models = self.manifest["pigment"]["models"]
        if method not in models:
            raise LibraryError(
                self.path, f"no pigment model {method!r} (has {', '.join(models)})", _FIX
            )
        return json.loads((self.path / models[method]).read_text())

    def exemplar(self, exemplar_id: str) -> Exemplar:
        """The exemplar with this id."""
        for e in self.exemplars:
            if e.id == exemplar_id:
                return e
        raise KeyError(f"{self.path}: no exemplar {exemplar_id!r}")


_FIX = "rebuild or re-fetch the release (dvc pull / dvc get); never edit a release by hand"


def load(path: Path | str) -> Library:
    """Open and verify a released library folder (the one holding ``library.json``).

    Raises
    ------
    LibraryError
        No or unreadable ``library.json``, an unknown schema version or kind, a listed file
        missing, or any file whose sha256 differs from the manifest's; the message names
        the file.
    """
    root = Path(path)
    manifest_path = root / "library.json"
    try:
        manifest = json.loads(manifest_path.read_text())
    except FileNotFoundError as exc:
        raise LibraryError(manifest_path, "not found", "point at a release folder") from exc
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise LibraryError(manifest_path, f"not valid JSON ({exc})", _FIX) from exc
    schema = manifest.get("schema_version")
    if schema != SCHEMA_VERSION:
        raise LibraryError(
            manifest_path,
            f"schema version {schema!r} is not supported (this reader reads {SCHEMA_VERSION})",
            "use the pipeline version that released it, or re-release it with this one",
        )
    if manifest.get("kind") not in KINDS:
        raise LibraryError(manifest_path, f"unknown kind {manifest.get('kind')!r}", _FIX)
    files = manifest.get("files")
    if not isinstance(files, dict) or not files:
        raise LibraryError(manifest_path, "no file checksums", _FIX)
    # The manifest checks itself too: its own hash over everything but that field.
    body = {k: v for k, v in manifest.items() if k != "manifest_sha256"}
    text = json.dumps(body, indent=2, sort_keys=True) + "\n"
    if sha256_bytes(text.encode()) != manifest.get("manifest_sha256"):
        raise LibraryError(manifest_path, "edited after release (manifest hash differs)", _FIX)
    for name, expected in sorted(files.items()):
        file = root / name
        if ".." in Path(name).parts or not file.is_file():
            raise LibraryError(file, "missing from the release", _FIX)
        if sha256_file(file) != expected:
            raise LibraryError(file, "checksum differs from library.json (tampered)", _FIX)
    exemplars = tuple(
        Exemplar(entry["id"], entry, root / entry["arrays"]) for entry in manifest["exemplars"]
    )
    return Library(root, manifest, exemplars)
