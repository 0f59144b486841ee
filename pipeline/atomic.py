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


@contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success fsync it and rename it onto ``path``.

    The temporary name keeps the suffix so that format-sniffing writers (OpenImageIO,
    tifffile) still pick the right format. On an exception the temporary file is removed.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # pid and thread: two writers never share a temporary file.
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}-{threading.get_ident()}{path.suffix}")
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
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    old = path.with_name(f".{path.name}.old{os.getpid()}")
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
