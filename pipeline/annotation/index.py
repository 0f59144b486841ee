"""The exemplars an annotator can work on, per library, with their state (docs/architecture.md §4).

The index is built from the mask stage's output, ``<masks>/<library>/<exemplar_id>/``
(each with an ``exemplar.json``). Requests name exemplars by library and id; only names
found here are ever turned into paths, so a request cannot reach any other file.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from pipeline.formats.annotation import ID_PATTERN, Annotation

STATES = ("todo", "done", "rejected", "flagged", "broken")
"""An exemplar's state in the queue: annotation status ``accepted`` shows as ``done``;
``broken``: its annotation file on disk does not follow the schema (edited by hand)."""


@dataclass(frozen=True)
class ExemplarEntry:
    """One exemplar of the index."""

    library: str
    exemplar_id: str
    folder: Path
    size_px: tuple[int, int]


def state_of(annotation: Annotation | None) -> str:
    """The queue state of an exemplar given its annotation (None: never saved)."""
    if annotation is None or annotation.status == "todo":
        return "todo"
    return "done" if annotation.status == "accepted" else annotation.status


class ExemplarIndex:
    """Libraries and exemplars under a mask folder; rescanned by :meth:`refresh`."""

    def __init__(self, masks_root: Path):
        self.masks_root = Path(masks_root)
        self._entries: dict[str, dict[str, ExemplarEntry]] = {}
        self.refresh()

    def refresh(self) -> None:
        """Rescan the mask folder (new exemplars appear, removed ones go)."""
        entries: dict[str, dict[str, ExemplarEntry]] = {}
        for record_path in sorted(self.masks_root.glob("*/*/exemplar.json")):
            folder = record_path.parent
            library, exemplar_id = folder.parent.name, folder.name
            if not (ID_PATTERN.match(library) and ID_PATTERN.match(exemplar_id)):
                continue
            try:
                size = json.loads(record_path.read_text())["size_px"]
            except (OSError, ValueError, KeyError):
                continue  # a folder the mask stage is still writing, or a broken one
            entries.setdefault(library, {})[exemplar_id] = ExemplarEntry(
                library, exemplar_id, folder, (int(size[0]), int(size[1]))
            )
        self._entries = entries

    def libraries(self) -> list[str]:
        """Library names, sorted."""
        return sorted(self._entries)

    def exemplars(self, library: str) -> list[ExemplarEntry]:
        """A library's exemplars in id order (KeyError for an unknown library)."""
        return list(self._entries[library].values())

    def get(self, library: str, exemplar_id: str) -> ExemplarEntry:
        """One exemplar (KeyError when the index does not hold it)."""
        return self._entries[library][exemplar_id]
