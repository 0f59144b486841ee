"""Revision-checked pen recordings, ``<root>/<artist>/<page>.json`` (docs/formats/pen.md).

The same rules as annotations (:mod:`pipeline.annotation.store`): a save names the
revision it was based on; under the artist folder's lock a stale base is refused with the
current recording, otherwise the page is written with revision + 1, atomically. File
names come from validated names only (letters, digits, ``.``, ``_``, ``-``; no ``..``).
"""

from __future__ import annotations

import json
from pathlib import Path

from pipeline.annotation.store import checked_save
from pipeline.atomic import dumps_json, write_bytes_atomic
from pipeline.formats.annotation import ID_PATTERN
from pipeline.formats.pen import Recording, RecordingError, parse_recording


def check_name(value: str, what: str) -> str:
    """``value`` if it is a safe artist or page name, else a RecordingError."""
    if not ID_PATTERN.match(value) or ".." in value:
        raise RecordingError(what, f"{value!r} is no name", "use letters, digits, '.', '_', '-'")
    return value


class PenStore:
    """The pen recordings under ``root``."""

    def __init__(self, root: Path):
        self.root = Path(root)

    def path(self, artist: str, page: str) -> Path:
        return self.root / check_name(artist, "artist") / f"{check_name(page, 'page')}.json"

    def read(self, artist: str, page: str) -> Recording | None:
        """The saved page, or None when there is none yet.

        Raises
        ------
        RecordingError
            The file exists but does not follow docs/formats/pen.md.
        """
        path = self.path(artist, page)
        if not path.is_file():
            return None
        try:
            obj = json.loads(path.read_bytes())
        except (ValueError, RecursionError) as exc:
            raise RecordingError(path, f"not JSON ({exc})", "fix or delete the file") from None
        return parse_recording(obj, str(path))

    def pages(self) -> list[dict]:
        """Every saved page: artist, page, revision, strokes (broken files flagged)."""
        out = []
        if not self.root.is_dir():
            return out
        for folder in sorted(p for p in self.root.iterdir() if p.is_dir()):
            for file in sorted(folder.glob("*.json")):
                entry = {"artist": folder.name, "page": file.stem}
                try:
                    recording = self.read(folder.name, file.stem)
                    entry.update(revision=recording.revision, strokes=len(recording.strokes))
                except RecordingError as exc:
                    entry["problem"] = str(exc)
                out.append(entry)
        return out

    def save(self, recording: Recording) -> Recording:
        """Save ``recording`` (its ``revision`` is the base revision); return what was written.

        Raises
        ------
        StaleRevisionError
            The file is no longer at the base revision; carries the current recording.
        RecordingError
            The file on disk is broken; nothing is written.
        """
        path = self.path(recording.artist, recording.page)
        return checked_save(
            path,
            recording,
            lambda: self.read(recording.artist, recording.page),
            lambda saved: write_bytes_atomic(path, dumps_json(saved.to_json()).encode()),
        )
