"""Typed, verified, lazily loaded view of a released library (docs/formats/library.md)."""

from __future__ import annotations

import io
import json
import re
import zipfile
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from pipeline.errors import InputError
from pipeline.hashing import sha256_bytes, sha256_file

SCHEMA_VERSION = 1
KINDS = ("shape", "decorative", "smear", "smudge", "pigment", "pen")
PEN_ATTRIBUTES = ("pressure", "tilt_x", "tilt_y", "rotation")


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
    """One exemplar of a library; its arrays load from its ``.npz`` on first use.

    The archive's bytes are read once, checked against the manifest's sha256 again (the
    file may have changed since :func:`load`) and parsed from memory.
    """

    id: str
    record: dict
    path: Path
    sha256: str
    library: Path
    files: dict[str, str] = field(repr=False)
    _arrays: dict = field(default_factory=dict, repr=False)

    @cached_property
    def _npz(self) -> np.lib.npyio.NpzFile:
        return np.load(io.BytesIO(_verified_bytes(self.path, self.sha256)), allow_pickle=False)

    @property
    def array_names(self) -> tuple[str, ...]:
        """The names of the arrays in the exemplar's ``.npz``."""
        return tuple(self._npz.files)

    def array(self, name: str) -> np.ndarray:
        """Any array of the exemplar's ``.npz`` by name (``lightness_1``, ``sdf_0``, …)."""
        if name not in self._arrays:
            if name not in self._npz.files:
                raise KeyError(f"{self.path}: no array {name!r} (has {', '.join(self._npz.files)})")
            self._arrays[name] = self._npz[name]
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
        return _verified_json(self.library, self.record["record"], self.files)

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
        return _verified_json(self.path, models[method], self.manifest["files"])

    def pen_strokes(self) -> PenStrokes:
        """A pen library's strokes (§2.3), read and checked again as they load.

        Raises
        ------
        LibraryError
            Not a pen library, or arrays that do not fit together (shapes, offsets, NaN).
        """
        if self.kind != "pen":
            raise LibraryError(
                self.path, f"a {self.kind!r} library holds no pen strokes", "open a pen one"
            )
        name = self.manifest["pen"]["strokes"]
        file = _inside(self.path, name)
        arrays = np.load(
            io.BytesIO(_verified_bytes(file, self.manifest["files"][name])), allow_pickle=False
        )
        return _pen_strokes(file, arrays, float(self.manifest["pen"]["spacing_px"]))

    def exemplar(self, exemplar_id: str) -> Exemplar:
        """The exemplar with this id."""
        for e in self.exemplars:
            if e.id == exemplar_id:
                return e
        raise KeyError(f"{self.path}: no exemplar {exemplar_id!r}")


@dataclass(frozen=True)
class PenStrokes:
    """The strokes of a pen library, concatenated: stroke ``k`` is rows
    ``offsets[k]:offsets[k + 1]`` (docs/formats/library.md, kind pen)."""

    positions: np.ndarray  # (N, 2) px
    pose: np.ndarray  # (N, 4) PEN_ATTRIBUTES: pressure 0-1, tilt_x, tilt_y, rotation (deg)
    offsets: np.ndarray  # (S + 1,)
    features: dict[str, np.ndarray]  # design → (N, F)
    spacing: float


def _pen_strokes(file: Path, arrays, spacing: float) -> PenStrokes:
    """Check that a pen library's arrays fit together."""
    try:
        positions, pose, offsets = arrays["positions"], arrays["pose"], arrays["offsets"]
        features = {
            k[len("features_") :]: arrays[k].astype(np.float64)
            for k in arrays.files
            if k.startswith("features_")
        }
    except KeyError as exc:
        raise LibraryError(file, f"no array {exc}", _FIX) from None
    n = len(positions)
    ok = (
        positions.shape == (n, 2)
        and pose.shape == (n, len(PEN_ATTRIBUTES))
        and offsets.ndim == 1
        and len(offsets) >= 2
        and offsets.dtype.kind in "iu"
        and offsets[0] == 0
        and offsets[-1] == n
        and np.all(np.diff(offsets) >= 2)
        and features
        and all(f.ndim == 2 and len(f) == n for f in features.values())
        and all(np.all(np.isfinite(a)) for a in (positions, pose, *features.values()))
        and np.isfinite(spacing)
        and spacing > 0
    )
    if not ok:
        raise LibraryError(file, "pen arrays that do not fit together", _FIX)
    return PenStrokes(
        positions.astype(np.float64),
        pose.astype(np.float64),
        offsets.astype(np.int64),
        features,
        spacing,
    )


_FIX = "rebuild or re-fetch the release (dvc pull / dvc get); never edit a release by hand"
MAX_ARRAY_BYTES = 1 << 30
"""Largest array a library may declare (1 GiB): a larger one is refused unread."""
_SHA256 = re.compile(r"^[0-9a-f]{64}$")
_ARRAY_KINDS = "biuf"
"""dtype kinds an archive may hold: bool, integers, floats (never objects)."""


def _inside(root: Path, name: object) -> Path:
    """``root / name`` for a relative path that stays inside ``root`` as a regular file
    (no absolute path, no ``..``, no symlink anywhere on the way), or a LibraryError."""
    if not isinstance(name, str) or not name or "\\" in name:
        raise LibraryError(root / "library.json", f"bad file name {name!r}", _FIX)
    relative = Path(name)
    if relative.is_absolute() or ".." in relative.parts or relative.parts[0] == "":
        raise LibraryError(root / "library.json", f"{name!r} lies outside the library", _FIX)
    file = root / relative
    at = root
    for part in relative.parts:
        at = at / part
        if at.is_symlink():
            raise LibraryError(file, "is a symbolic link (a library holds its own files)", _FIX)
    if not file.is_file():
        raise LibraryError(file, "missing from the release", _FIX)
    return file


def _verified_bytes(file: Path, expected: str) -> bytes:
    """The file's bytes, if their sha256 is the manifest's."""
    try:
        data = file.read_bytes()
    except OSError as exc:
        raise LibraryError(file, f"unreadable ({exc.strerror or exc})", _FIX) from exc
    if sha256_bytes(data) != expected:
        raise LibraryError(file, "checksum differs from library.json (tampered)", _FIX)
    return data


def _sha256_of(file: Path) -> str:
    try:
        return sha256_file(file)
    except OSError as exc:
        raise LibraryError(file, f"unreadable ({exc.strerror or exc})", _FIX) from exc


def _verified_json(root: Path, name: str, files: dict[str, str]) -> dict:
    """A JSON file of the library, checked against the manifest's ``files`` as it is read."""
    file = _inside(root, name)
    if name not in files:
        raise LibraryError(file, "not listed in library.json's files", _FIX)
    try:
        return json.loads(_verified_bytes(file, files[name]))
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise LibraryError(file, f"not valid JSON ({exc})", _FIX) from exc


def _check_archive(file: Path, data: bytes) -> None:
    """Every member of an ``.npz`` is a ``.npy`` array of a plain dtype within
    :data:`MAX_ARRAY_BYTES`, checked from its header before anything is decompressed."""
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as archive:
            for info in archive.infolist():
                if not info.filename.endswith(".npy") or info.file_size > MAX_ARRAY_BYTES + 4096:
                    raise LibraryError(
                        file, f"member {info.filename!r} is no array or too large", _FIX
                    )
                with archive.open(info) as member:
                    version = np.lib.format.read_magic(member)
                    read_header = (
                        np.lib.format.read_array_header_1_0
                        if version == (1, 0)
                        else np.lib.format.read_array_header_2_0
                    )
                    shape, _, dtype = read_header(member)
                if dtype.kind not in _ARRAY_KINDS or dtype.hasobject:
                    raise LibraryError(file, f"array {info.filename!r} has dtype {dtype}", _FIX)
                if int(np.prod(shape, dtype=object)) * dtype.itemsize > MAX_ARRAY_BYTES:
                    raise LibraryError(
                        file, f"array {info.filename!r} declares shape {shape} (too large)", _FIX
                    )
    except (zipfile.BadZipFile, ValueError, EOFError) as exc:
        raise LibraryError(file, f"not a readable .npz archive ({exc})", _FIX) from exc


def _manifest_error(manifest_path: Path, what: str) -> LibraryError:
    return LibraryError(manifest_path, what, _FIX)


def _check_structure(manifest: object, manifest_path: Path) -> dict:
    """The manifest's shape: every field the reader uses, of the type it uses."""
    for key in ("name", "version"):
        if not isinstance(manifest.get(key), str):
            raise _manifest_error(manifest_path, f"has no {key!r} string")
    files = manifest.get("files")
    if not isinstance(files, dict) or not files:
        raise _manifest_error(manifest_path, "no file checksums")
    for name, digest in files.items():
        if not isinstance(digest, str) or not _SHA256.match(digest):
            raise _manifest_error(manifest_path, f"{name!r} has no sha256 checksum")
    exemplars = manifest.get("exemplars")
    if not isinstance(exemplars, list):
        raise _manifest_error(manifest_path, "has no list of exemplars")
    for entry in exemplars:
        if not isinstance(entry, dict) or not all(
            isinstance(entry.get(k), str) for k in ("id", "arrays", "record")
        ):
            raise _manifest_error(manifest_path, "has an exemplar without id, arrays and record")
        for key in ("arrays", "record"):
            if entry[key] not in files:
                raise _manifest_error(manifest_path, f"{entry[key]!r} is not listed in files")
    if manifest["kind"] == "pigment":
        pigment = manifest.get("pigment")
        models = pigment.get("models") if isinstance(pigment, dict) else None
        if not isinstance(models, dict) or not all(
            isinstance(v, str) and v in files for v in models.values()
        ):
            raise _manifest_error(manifest_path, "has pigment models not listed in files")
    if manifest["kind"] == "pen":
        pen = manifest.get("pen")
        if (
            not isinstance(pen, dict)
            or pen.get("strokes") not in files
            or not isinstance(pen.get("spacing_px"), (int, float))
        ):
            raise _manifest_error(manifest_path, "has no pen strokes listed in files")
    return manifest


def latest_release(name: str, root: Path | str = "processed/libraries") -> Path:
    """``root/<name>/<highest version>``: the newest release of a library.

    Raises
    ------
    LibraryError
        No version of ``name`` is released under ``root``.
    """
    versions = []
    for manifest in Path(root, name).glob("*/library.json"):
        parts = manifest.parent.name.split(".")
        if len(parts) == 3 and all(p.isdigit() for p in parts):
            versions.append((tuple(int(p) for p in parts), manifest.parent))
    if not versions:
        raise LibraryError(Path(root, name), "no release", "run ./run demo or dvc repro first")
    return max(versions)[1]


def load(path: Path | str) -> Library:
    """Open and verify a released library folder (the one holding ``library.json``).

    Trusts nothing it has not checked: the manifest's structure; every file it will open
    listed in ``files``, a regular file inside the folder (no absolute path, ``..`` or
    symlink), with the listed sha256 (checked again when an exemplar's arrays are first
    read); every array declared in an archive of a plain dtype and at most
    :data:`MAX_ARRAY_BYTES`. Nothing is ever unpickled.

    Raises
    ------
    LibraryError
        No or unreadable ``library.json``, a malformed manifest, an unknown schema version
        or kind, a listed file missing or outside the folder, an unlisted file referenced,
        an oversized or non-numeric array, or any file whose sha256 differs from the
        manifest's; the message names the file.
    """
    root = Path(path)
    manifest_path = root / "library.json"
    try:
        manifest = json.loads(manifest_path.read_text())
    except FileNotFoundError as exc:
        raise LibraryError(manifest_path, "not found", "point at a release folder") from exc
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise LibraryError(manifest_path, f"not valid JSON ({exc})", _FIX) from exc
    except OSError as exc:
        raise LibraryError(manifest_path, f"unreadable ({exc.strerror or exc})", _FIX) from exc
    if not isinstance(manifest, dict):
        raise _manifest_error(manifest_path, "is not a JSON object")
    schema = manifest.get("schema_version")
    if schema != SCHEMA_VERSION:
        raise LibraryError(
            manifest_path,
            f"schema version {schema!r} is not supported (this reader reads {SCHEMA_VERSION})",
            "use the pipeline version that released it, or re-release it with this one",
        )
    if manifest.get("kind") not in KINDS:
        raise LibraryError(manifest_path, f"unknown kind {manifest.get('kind')!r}", _FIX)
    _check_structure(manifest, manifest_path)
    # The manifest checks itself too: its own hash over everything but that field.
    body = {k: v for k, v in manifest.items() if k != "manifest_sha256"}
    text = json.dumps(body, indent=2, sort_keys=True) + "\n"
    if sha256_bytes(text.encode()) != manifest.get("manifest_sha256"):
        raise LibraryError(manifest_path, "edited after release (manifest hash differs)", _FIX)
    files = manifest["files"]
    for name, expected in sorted(files.items()):
        file = _inside(root, name)
        if name.endswith(".npz"):
            _check_archive(file, _verified_bytes(file, expected))
        elif _sha256_of(file) != expected:
            raise LibraryError(file, "checksum differs from library.json (tampered)", _FIX)
    exemplars = tuple(
        Exemplar(e["id"], e, _inside(root, e["arrays"]), files[e["arrays"]], root, files)
        for e in manifest["exemplars"]
    )
    return Library(root, manifest, exemplars)
