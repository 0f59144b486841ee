"""Revision-checked annotation files, safe for several annotators at once (docs/architecture.md §4).

A save names the revision it was based on. Under the library folder's lock the store
reads the file's current revision; if the base is stale the save is refused with the
current annotation (the UI shows the conflict), otherwise the annotation is written with
revision + 1, atomically (temp file, fsync, rename, fsync of the folder). The lock is an
``flock`` on the library folder itself, so two server processes on the same folder are
serialised too, and nothing but the annotation files appears in ``raw/annotations/``
(it is a DVC dependency).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import TypeVar

from pipeline.atomic import folder_lock
from pipeline.formats.annotation import (
    Annotation,
    annotation_path,
    load_annotation,
    save_annotation,
)

R = TypeVar("R")


class StaleRevisionError(Exception):
    """A save based on a revision that is no longer the file's (HTTP 409)."""

    def __init__(self, base_revision: int, current):
        self.base_revision = base_revision
        self.current = current
        now = 0 if current is None else current.revision
        super().__init__(
            f"this save is based on revision {base_revision}, but the file is at revision {now}"
        )


def fsync_folder(folder: Path) -> None:
    """Make a rename in ``folder`` durable."""
    fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class AnnotationStore:
    """The annotation files under ``root`` (``<root>/<library>/<exemplar_id>.json``)."""

    def __init__(self, root: Path):
        self.root = Path(root)

    def read(self, library: str, exemplar_id: str) -> Annotation | None:
        """The saved annotation, or None when there is none yet.

        Raises
        ------
        AnnotationError
            The file exists but does not follow the schema.
        """
        path = annotation_path(self.root, library, exemplar_id)
        return load_annotation(path) if path.is_file() else None

    def save(self, annotation: Annotation) -> Annotation:
        """Save ``annotation`` (its ``revision`` is the base revision); return what was written.

        Raises
        ------
        StaleRevisionError
            The file is no longer at the base revision; carries the current annotation.
        AnnotationError
            The file on disk is broken (edited by hand); nothing is written.
        """
        path = annotation_path(self.root, annotation.library, annotation.exemplar_id)
        return checked_save(
            path,
            annotation,
            lambda: load_annotation(path) if path.is_file() else None,
            lambda saved: save_annotation(path, saved),
        )


def checked_save(path: Path, record: R, read: Callable[[], R | None], write) -> R:
    """Write ``record`` (a dataclass with a ``revision``: the base it was made from) at
    ``path`` with revision + 1, under the folder's lock, if the file is still at that base.

    ``read()`` gives the file's current record (None: no file yet) and may raise what a
    broken file raises; ``write(saved)`` writes atomically.

    Raises
    ------
    StaleRevisionError
        The file is no longer at the base revision; carries the current record.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    with folder_lock(path.parent):
        current = read()
        now = 0 if current is None else current.revision
        if record.revision != now:
            raise StaleRevisionError(record.revision, current)
        saved = replace(record, revision=now + 1)
        write(saved)
        fsync_folder(path.parent)
    return saved
