"""Atomic file output: write to a temporary file beside the target, fsync, then rename.

A crash or an error part-way never leaves a half-written output (docs/architecture.md §0,
bad input).
"""

from __future__ import annotations

import json
import os
import shutil
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

TEMPORARY = ".tmp"
"""Temporary files are ``.<stem>.tmp<pid>-<thread><suffix>``, temporary folders
``.<name>.tmp<pid>``: dot-files, which no stage takes as input."""


def is_hidden(path: Path) -> bool:
    """A dot-file or dot-folder: a temporary output, or not the user's (``.DS_Store``)."""
    return Path(path).name.startswith(".")


def sweep_temporaries(folder: Path) -> list[Path]:
    """Remove what writers killed part-way left in ``folder`` (not recursively)."""
    swept = []
    for path in sorted(Path(folder).glob(f".*{TEMPORARY}*")) if Path(folder).is_dir() else []:
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink()
        swept.append(path)
    return swept


@contextmanager
def outputs_together(out_dir: Path, stem: str) -> Iterator[Path]:
    """A temporary folder for one item's outputs; on success each file is renamed into
    ``out_dir`` (``.json`` files last: readers take an item by its record), on an
    exception nothing appears. The folder is a dot-folder :func:`sweep_temporaries` removes
    if the process dies."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    staging = out_dir / f".{stem}{TEMPORARY}{os.getpid()}-{threading.get_ident()}"
    staging.mkdir()
    try:
        yield staging
        files = sorted(staging.iterdir(), key=lambda p: (p.suffix == ".json", p.name))
        for file in files:
            os.replace(file, out_dir / file.name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


@contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success fsync it and rename it onto ``path``.

    The temporary name keeps the suffix so that format-sniffing writers (OpenImageIO,
    tifffile) still pick the right format. On an exception the temporary file is removed.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # pid and thread: two writers never share a temporary file.
    tmp = path.with_name(
        f".{path.stem}{TEMPORARY}{os.getpid()}-{threading.get_ident()}{path.suffix}"
    )
    try:
        yield tmp
        with open(tmp, "rb+") as handle:
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def dumps_json(obj: Any) -> str:
    """Deterministic JSON text: sorted keys, two-space indent, trailing newline."""
    return json.dumps(obj, indent=2, sort_keys=True, allow_nan=False) + "\n"


def write_json_atomic(path: Path, obj: Any) -> None:
    """Write ``obj`` as deterministic JSON to ``path`` atomically."""
    write_bytes_atomic(path, dumps_json(obj).encode())


@contextmanager
def atomic_dir(path: Path) -> Iterator[Path]:
    """Yield a temporary folder beside ``path``; on success it replaces ``path`` as a whole.

    Readers see either the old folder or the complete new one, never a mix.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}{TEMPORARY}{os.getpid()}")
    old = path.with_name(f".{path.name}{TEMPORARY}{os.getpid()}-old")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        yield tmp
        if path.exists():
            os.replace(path, old)
        os.replace(tmp, path)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        shutil.rmtree(old, ignore_errors=True)


def remove_stale_dirs(out_dir: Path, keep: set[str]) -> list[str]:
    """Delete the sub-folders of ``out_dir`` not named in ``keep``; return their names.

    Stages whose output folder persists between runs (DVC ``persist``) call this so an
    exemplar that left the input leaves the output too.
    """
    stale = sorted(p.name for p in Path(out_dir).iterdir() if p.is_dir() and p.name not in keep)
    for name in stale:
        shutil.rmtree(Path(out_dir) / name)
    return stale


def npz_bytes(arrays: dict[str, Any]) -> bytes:
    """A ``.npz`` archive with deterministic bytes (numpy's own writer stamps the time).

    Members are stored uncompressed in sorted order with a fixed date; each is a plain
    ``.npy`` (no pickles), so ``numpy.load(..., allow_pickle=False)`` reads it.
    """
    import io
    import zipfile

    import numpy as np

    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_STORED) as archive:
        for name in sorted(arrays):
            array = np.ascontiguousarray(arrays[name])
            if array.dtype == object:
                raise TypeError(f"{name}: object arrays would need pickles")
            member = io.BytesIO()
            np.lib.format.write_array(member, array, allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.external_attr = 0o644 << 16
            archive.writestr(info, member.getvalue())
    return buffer.getvalue()


def write_npz_atomic(path: Path, arrays: dict[str, Any]) -> None:
    """Write :func:`npz_bytes` of ``arrays`` to ``path`` atomically."""
    write_bytes_atomic(path, npz_bytes(arrays))


@contextmanager
def folder_lock(folder: Path) -> Iterator[None]:
    """An exclusive ``flock`` on a folder (blocks until it is free): writers in other
    processes that take it too are serialised, and nothing is written into the folder."""
    import fcntl

    fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)
