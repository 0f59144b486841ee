"""The library reader trusts nothing it has not checked (docs/formats/library.md): each case
is a release made by the release writer and then tampered with the way an attacker or a
broken copy would."""

from __future__ import annotations

import io
import json
import os
import zipfile
from pathlib import Path

import numpy as np
import pytest

from pipeline.atomic import dumps_json
from pipeline.hashing import sha256_bytes
from pipeline.library import LibraryError, load
from pipeline.release.folder import ReleaseFolder
from pipeline.runtime.interaction import IMAGES, Interaction


def _npz(**arrays: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def _release(root: Path, arrays: bytes | None = None, **changes) -> Path:
    """A one-exemplar smudge release under ``root`` (the manifest edited by ``changes``,
    then re-hashed as a careful forger would)."""
    root.mkdir(parents=True, exist_ok=True)
    folder = ReleaseFolder(root)
    folder.put("exemplars/a.npz", arrays or _npz(operator=np.zeros((4, 4), np.float32)))
    folder.put("exemplars/a.json", dumps_json({"exemplar": {}}).encode())
    entry = {"id": "a", "arrays": "exemplars/a.npz", "record": "exemplars/a.json"}
    manifest = folder.write_manifest("t", "0.1.0", "smudge", {}, [], [entry])
    if changes:
        manifest.pop("manifest_sha256")
        manifest.update(changes)
        manifest["manifest_sha256"] = sha256_bytes(dumps_json(manifest).encode())
        (root / "library.json").write_text(dumps_json(manifest))
    return root


def _refused(root: Path, message: str) -> None:
    with pytest.raises(LibraryError, match=message):
        load(root)


def test_a_sound_release_loads(tmp_path):
    library = load(_release(tmp_path / "ok"))
    assert library.exemplars[0].operator.shape == (4, 4)
    assert library.exemplars[0].details == {"exemplar": {}}


def test_files_outside_the_folder_are_never_read(tmp_path):
    outside = tmp_path / "outside.npz"
    outside.write_bytes(_npz(operator=np.ones((4, 4), np.float32)))
    digest = sha256_bytes(outside.read_bytes())
    ok = json.loads((_release(tmp_path / "ref") / "library.json").read_text())
    files = dict(ok["files"])
    # An exemplar's arrays must be listed in files.
    entry = {"id": "a", "arrays": str(outside), "record": "exemplars/a.json"}
    _refused(_release(tmp_path / "unlisted", exemplars=[entry]), "is not listed in files")
    # Listed, with the right checksum, but absolute, or reached through "..".
    for name in (str(outside), "../outside.npz", "/etc/passwd"):
        listed = {**files, name: digest}
        entry = {"id": "a", "arrays": name, "record": "exemplars/a.json"}
        root = _release(tmp_path / f"abs{len(name)}", files=listed, exemplars=[entry])
        _refused(root, "lies outside the library")
    # A symlink inside the folder pointing out of it.
    root = _release(tmp_path / "link")
    (root / "exemplars" / "b.npz").symlink_to(outside)
    entry = {"id": "a", "arrays": "exemplars/b.npz", "record": "exemplars/a.json"}
    root = _release(root, files={**files, "exemplars/b.npz": digest}, exemplars=[entry])
    _refused(root, "symbolic link")


@pytest.mark.parametrize(
    ("manifest", "message"),
    [
        ([1, 2], "not a JSON object"),
        ({"schema_version": 1, "kind": "smudge"}, "no 'name' string"),
    ],
)
def test_a_malformed_manifest_is_a_library_error(tmp_path, manifest, message):
    (tmp_path / "library.json").write_text(json.dumps(manifest))
    _refused(tmp_path, message)


def test_malformed_fields_are_library_errors(tmp_path):
    _refused(_release(tmp_path / "a", exemplars={"a": 1}), "no list of exemplars")
    _refused(_release(tmp_path / "b", exemplars=[{"id": "a"}]), "without id, arrays and record")
    _refused(_release(tmp_path / "c", files={"exemplars/a.npz": "0" * 12}), "no sha256")
    deep = tmp_path / "d"
    deep.mkdir()
    (deep / "library.json").write_text("[" * 100000 + "]" * 100000)
    _refused(deep, "not valid JSON")


def test_oversized_or_object_arrays_are_refused_unread(tmp_path):
    # A header declaring 10¹² float64 (8 TB) over a few bytes of data.
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        header, {"descr": "<f8", "fortran_order": False, "shape": (10**12,)}
    )
    bomb = io.BytesIO()
    with zipfile.ZipFile(bomb, "w") as archive:  # the magic, the header, a little data
        archive.writestr("operator.npy", header.getvalue() + b"\0" * 64)
    _refused(_release(tmp_path / "bomb", arrays=bomb.getvalue()), "too large")
    objects = _npz(operator=np.array([{"a": 1}], dtype=object))
    _refused(_release(tmp_path / "objects", arrays=objects), "dtype object")


def test_a_file_changed_after_loading_is_caught_when_read(tmp_path):
    library = load(_release(tmp_path / "swap"))
    path = tmp_path / "swap" / "exemplars" / "a.npz"
    path.write_bytes(_npz(operator=np.ones((4, 4), np.float32)))
    os.utime(path)
    with pytest.raises(LibraryError, match="tampered"):
        _ = library.exemplars[0].operator


def test_a_smudge_exemplar_short_of_an_image_or_with_mismatched_ones_is_refused(tmp_path):
    """The runtime reads a smudge's operator at the pixels its u, v and Ω give (§3.7.3):
    images that do not all cover the same pixels are a library error, not a wrong picture."""
    with pytest.raises(LibraryError, match="no u, v, omega, psi, background, foreground image"):
        Interaction(load(_release(tmp_path / "short")))
    images = {name: np.zeros((4, 4), np.float32) for name in IMAGES}
    images["attenuation"] = np.ones((5, 4), np.float32)
    with pytest.raises(LibraryError, match="images of different shapes"):
        Interaction(load(_release(tmp_path / "mismatched", _npz(**images))))
