"""Paintings on disk, and the open ones in memory with their canvases (docs/studio.md).

A painting is ``<folder>/<name>.json`` (:mod:`pipeline.runtime.painting`), written
atomically with its revision + 1 on every change, under the folder's ``flock`` (two
servers on one folder are serialised). An open painting keeps its canvas: a new stroke is
laid on it, never the whole log again, and what it changed is kept (a canvas
:class:`~pipeline.runtime.canvas.Patch`) for the last :data:`UNDO_DEPTH` strokes (at most
:data:`UNDO_BYTES`), so an undo puts those pixels back; an undo further back replays the
log without the stroke.
"""

from __future__ import annotations

import json
import re
import threading
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

from pipeline.atomic import folder_lock, write_bytes_atomic
from pipeline.library.reader import Library, LibraryError, latest_release, load
from pipeline.runtime.canvas import Canvas, Patch
from pipeline.runtime.painting import (
    LibraryRef,
    Painter,
    Painting,
    PaintingError,
    check_painted_stroke,
    open_libraries,
    parse_painting,
    replay,
    stroke_json,
)

NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")
"""A painting's name: its file's stem (no path ever comes from a request)."""
MAX_OPEN = 8
"""Open paintings kept in memory (a 1000 × 1000 canvas holds ≈ 40 MB)."""
UNDO_DEPTH = 32
"""Strokes per open painting whose changed pixels are kept for undo (a 1000-px stroke 60
px wide ≈ 3 MB)..."""
UNDO_BYTES = 128 << 20
"""... as long as they hold at most this much (the oldest are let go first)."""


def _write(path: Path, painting: Painting, new: bool = False) -> None:
    """The painting file, atomically, under the folder's lock (``new``: only if there is
    none yet, else FileExistsError); compact JSON with sorted keys (:meth:`Painting.dumps`),
    since a long log is written again after every stroke."""
    text = painting.dumps()
    with folder_lock(path.parent):
        if new and path.exists():
            raise FileExistsError(path.stem)
        write_bytes_atomic(path, (text + "\n").encode())


class NotFound(LookupError):
    """No such painting or library."""


@dataclass
class OpenPainting:
    """A painting, its canvas as the log paints it, what the last strokes changed
    (``patches[-1]``: the last stroke's), and what undo took back, latest last:
    ``("stroke", s)`` a stroke taken off, ``("version", s)`` a refined stroke replaced by
    itself without its latest refinement."""

    painting: Painting
    canvas: Canvas
    painter: Painter
    redo: list[tuple[str, dict]] = field(default_factory=list)
    patches: deque[Patch] = field(default_factory=lambda: deque(maxlen=UNDO_DEPTH))
    lock: threading.Lock = field(default_factory=threading.Lock)

    @property
    def full(self) -> tuple[int, int, int, int]:
        return 0, 0, self.painting.width, self.painting.height

    def take_off(self) -> tuple[dict, tuple[int, int, int, int]]:
        """Take the last stroke off the log and the canvas (its patch put back, or the
        log replayed without it); the stroke and the window that changed."""
        stroke = self.painting.strokes.pop()
        if self.patches:
            patch = self.patches.pop()
            self.canvas.restore(patch)
            return stroke, patch.window
        self.canvas = replay(self.painting, self.painter.libraries)
        return stroke, self.full

    def lay(self, stroke: dict) -> tuple[int, int, int, int]:
        """Lay a checked stroke on the canvas, keeping what it changed; the window it may
        have changed. A stroke that fails leaves the canvas as it was."""
        self.canvas.begin_patch()
        try:
            window = self.painter.apply(self.canvas, stroke)
        except Exception:  # nothing half-laid stays on the canvas
            self.canvas.restore(self.canvas.end_patch())
            raise
        self.patches.append(self.canvas.end_patch())
        while len(self.patches) > 1 and sum(p.nbytes for p in self.patches) > UNDO_BYTES:
            self.patches.popleft()
        return window


class Studio:
    """The paintings of ``folder`` painted with the releases under ``libraries``."""

    def __init__(self, folder: Path, libraries: Path) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.libraries_root = Path(libraries)
        self._open: dict[str, OpenPainting] = {}
        self._released: dict[Path, Library] = {}
        self._lock = threading.Lock()

    # Libraries ------------------------------------------------------------------------

    def released(self) -> list[Library]:
        """The newest release of every library under the root, verified once each."""
        found = []
        for folder in sorted(p for p in self.libraries_root.glob("*") if p.is_dir()):
            try:
                found.append(self._library(latest_release(folder.name, self.libraries_root)))
            except LibraryError:
                continue  # not released, or tampered: not offered
        return found

    def _library(self, folder: Path) -> Library:
        with self._lock:
            if folder not in self._released:
                self._released[folder] = load(folder)
            return self._released[folder]

    def latest(self, name: str) -> Library:
        """The newest release of library ``name`` (verified once), or NotFound."""
        return self._ref(name)[1]

    def _ref(self, name: str) -> tuple[LibraryRef, Library]:
        try:
            library = self._library(latest_release(name, self.libraries_root))
        except LibraryError as exc:
            raise NotFound(f"no released library {name!r}") from exc
        ref = LibraryRef(library.name, library.version, library.manifest["manifest_sha256"])
        return ref, library

    # Paintings ------------------------------------------------------------------------

    def path(self, name: str) -> Path:
        if not NAME.match(name):
            raise NotFound(f"{name[:64]!r} is not a painting name (letters, digits, - and _)")
        return self.folder / f"{name}.json"

    def names(self) -> list[str]:
        return sorted(p.stem for p in self.folder.glob("*.json") if NAME.match(p.stem))

    def create(self, name: str, width: int, height: int, paper: str) -> Painting:
        path = self.path(name)
        painting = parse_painting(
            {"schema": 1, "canvas": [width, height], "paper": paper}, f"painting {name}"
        )
        painting.revision = 1
        _write(path, painting, new=True)
        return painting

    def open(self, name: str) -> OpenPainting:
        """The open painting ``name`` (read, checked and replayed on first use)."""
        with self._lock:
            if name in self._open:
                return self._open[name]
        path = self.path(name)
        try:
            obj = json.loads(path.read_bytes())
        except FileNotFoundError:
            raise NotFound(f"no painting {name!r}") from None
        except (OSError, ValueError, RecursionError) as exc:
            raise PaintingError(f"{path}: not a readable painting ({exc})") from None
        painting = parse_painting(obj, str(path))
        painting.dumps()  # every stroke's text, once: the next save writes only the new one's
        libraries = open_libraries(painting, self.libraries_root)
        opened = OpenPainting(painting, replay(painting, libraries), Painter(libraries))
        with self._lock:
            if len(self._open) >= MAX_OPEN:
                self._open.pop(next(iter(self._open)))
            return self._open.setdefault(name, opened)

    def document(self, name: str) -> str:
        """The painting's JSON text, as its file holds it."""
        opened = self.open(name)
        with opened.lock:
            return opened.painting.dumps()

    def _save(self, name: str, opened: OpenPainting) -> None:
        opened.painting.revision += 1
        _write(self.path(name), opened.painting)

    def add_stroke(self, name: str, stroke: dict) -> tuple[OpenPainting, tuple | None]:
        """Lay ``stroke`` (its libraries by name) on the painting and save it; return the
        painting and the window that changed (None: a stroke of that id is there already)."""
        opened = self.open(name)
        with opened.lock:
            painting = opened.painting
            ids = {s.get("id") for s in painting.strokes}
            if stroke.get("id") is not None and stroke["id"] in ids:
                return opened, None  # a retried request: painted once
            roles = [
                r for r in ("library", "pigment", "smear", "hand") if isinstance(stroke.get(r), str)
            ]
            refs = dict(painting.libraries)
            for role in roles:
                if stroke[role] not in refs:
                    ref, library = self._ref(stroke[role])
                    refs[ref.name] = ref
                    opened.painter.libraries[ref.name] = library
            trial = Painting(painting.width, painting.height, painting.paper, refs)
            checked = check_painted_stroke(stroke, trial, f"stroke {len(painting.strokes)}")
            window = opened.lay(checked)
            painting.libraries = refs
            painting.strokes.append(checked)
            opened.redo.clear()
            self._save(name, opened)
            return opened, window

    def refine(self, name: str, refinement: object) -> tuple[OpenPainting, tuple[int, ...]]:
        """Re-synthesise the last stroke, a decorative one, inside a scribble (§4.5.5:
        ``{"mode": "add" | "erase", "points", "width"}``) and save; the painting and the
        window that changed. Undo takes the refinement back.

        Raises
        ------
        PaintingError
            No stroke, a last stroke that is not decorative, or a bad scribble.
        """
        opened = self.open(name)
        with opened.lock:
            strokes = opened.painting.strokes
            if not strokes:
                raise PaintingError("nothing to refine: paint a decorative stroke first")
            current, where = strokes[-1], f"stroke {len(strokes) - 1}"
            kind = opened.painter.libraries[current["library"]].kind
            if current["tool"] != "brush" or kind != "decorative":
                raise PaintingError(
                    f"{where}: a {kind} {current['tool']} stroke cannot be refined; refine "
                    "right after painting a decorative stroke"
                )
            raw = stroke_json(current)
            raw["refine"] = [*raw.get("refine", []), refinement]
            checked = check_painted_stroke(raw, opened.painting, where)
            _, before = opened.take_off()
            try:
                after = opened.lay(checked)
            except Exception:
                opened.lay(current)
                strokes.append(current)
                raise
            strokes.append(checked)
            opened.redo.clear()
            self._save(name, opened)
            return opened, _union(before, after)

    def undo(self, name: str) -> tuple[OpenPainting, tuple[int, int, int, int] | None]:
        """Take the last stroke's latest refinement back, or the stroke itself when it has
        none left (either can be redone), and save; the painting and the window that
        changed (None: nothing to undo). The log alone says what to take back, so undo
        peels a stroke's refinements one by one whenever it is the last stroke again (after
        the strokes above it were undone, or the painting reopened)."""
        opened = self.open(name)
        with opened.lock:
            if not opened.painting.strokes:
                return opened, None
            stroke, window = opened.take_off()
            if stroke.get("refine"):  # the last thing done to it was a refinement
                previous = _unrefined(stroke)
                window = _union(window, opened.lay(previous))
                opened.painting.strokes.append(previous)
                opened.redo.append(("version", stroke))
            else:
                opened.redo.append(("stroke", stroke))
            self._save(name, opened)
            return opened, window

    def redo(self, name: str) -> tuple[OpenPainting, tuple[int, int, int, int] | None]:
        """Lay the last undone stroke or refinement again and save; the painting and the
        window that changed (None: nothing to redo)."""
        opened = self.open(name)
        with opened.lock:
            if not opened.redo:
                return opened, None
            kind, stroke = opened.redo.pop()
            window = None
            if kind == "version":
                _, window = opened.take_off()
            laid = opened.lay(stroke)
            opened.painting.strokes.append(stroke)
            self._save(name, opened)
            return opened, laid if window is None else _union(window, laid)


def _unrefined(stroke: dict) -> dict:
    """A checked stroke without its latest refinement (§4.5.5), the rest as it was.

    >>> _unrefined({"tool": "brush", "refine": [{"mode": "add"}, {"mode": "erase"}]})
    {'tool': 'brush', 'refine': [{'mode': 'add'}]}
    >>> _unrefined({"tool": "brush", "refine": [{"mode": "add"}]})
    {'tool': 'brush'}
    """
    kept = {k: v for k, v in stroke.items() if k != "refine"}
    return {**kept, "refine": stroke["refine"][:-1]} if len(stroke["refine"]) > 1 else kept


def _union(a: tuple[int, ...], b: tuple[int, ...]) -> tuple[int, int, int, int]:
    """The window around two ``(x0, y0, x1, y1)`` windows."""
    return min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3])
