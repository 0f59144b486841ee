"""The annotation of one exemplar: what a person said about it (docs/architecture.md §4).

One JSON file per exemplar, ``raw/annotations/<library>/<exemplar_id>.json``::

    {
      "schema": 1,
      "exemplar_id": "shape-dry_brush-nikon5100-D65-s7-03",
      "library": "dry_brush",
      "mode": "endpoints",            # DecoBrush (§4.4.2): start and end points
      "start": [12.0, 40.5],          # exemplar px (x, y)
      "end": [310.0, 52.0],
      "spine": null,                  # RealBrush (§3.5.1) mode "spine": [[x, y], ...]
      "status": "accepted",           # todo | accepted | rejected | flagged
      "comment": "",
      "mask_edits": [{"op": "add", "radius_px": 4, "points": [[x, y], ...]}],
      "foreground": null,             # smear/smudge pairs: "a" or "b"
      "revision": 3,                  # +1 on every save (optimistic concurrency)
      "annotator": "kim"
    }

:func:`parse_annotation` validates a decoded JSON object and raises
:class:`AnnotationError` naming the file and the field; :func:`load_annotation` and
:func:`save_annotation` do the file I/O (atomic writes).
"""

from __future__ import annotations

import json
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path

from pipeline.atomic import write_json_atomic
from pipeline.errors import InputError

SCHEMA_VERSION = 1
MODES = ("endpoints", "spine")
STATUSES = ("todo", "accepted", "rejected", "flagged")
MASK_OPS = ("add", "erase")
ID_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,127}$")
"""Exemplar ids and library names: safe as file names (no separators, no ``..``)."""


class AnnotationError(InputError):
    """An annotation file that does not follow the schema."""


@dataclass(frozen=True)
class MaskEdit:
    """A brush stroke that adds to or erases from the exemplar's mask."""

    op: str
    radius_px: float
    points: tuple[tuple[float, float], ...]


@dataclass(frozen=True)
class Annotation:
    """A validated annotation (coordinates in the exemplar's px)."""

    exemplar_id: str
    library: str
    mode: str = "endpoints"
    start: tuple[float, float] | None = None
    end: tuple[float, float] | None = None
    spine: tuple[tuple[float, float], ...] | None = None
    status: str = "todo"
    comment: str = ""
    mask_edits: tuple[MaskEdit, ...] = field(default_factory=tuple)
    foreground: str | None = None
    revision: int = 0
    annotator: str = ""

    def to_json(self) -> dict:
        """The JSON object of this annotation (schema version included)."""
        obj = asdict(self)
        obj["schema"] = SCHEMA_VERSION
        for key in ("start", "end"):
            obj[key] = None if obj[key] is None else list(obj[key])
        obj["spine"] = None if self.spine is None else [list(p) for p in self.spine]
        obj["mask_edits"] = [
            {"op": e.op, "radius_px": e.radius_px, "points": [list(p) for p in e.points]}
            for e in self.mask_edits
        ]
        return obj


def _point(value, where: str, source: str) -> tuple[float, float]:
    if (
        not isinstance(value, list | tuple)
        or len(value) != 2
        or not all(isinstance(c, int | float) and not isinstance(c, bool) for c in value)
        or not all(abs(c) < MAX_COORDINATE for c in value)  # NaN fails too; 2**1100 no float
    ):
        raise AnnotationError(source, f"{where} must be a point [x, y] of two numbers", _FIX)
    return (float(value[0]), float(value[1]))


_FIX = "fix the file by hand or re-save it from the annotation UI"
MAX_COORDINATE = 1e7
"""Points further out than this (px) are no exemplar's."""


def parse_annotation(obj: object, source: str = "<annotation>") -> Annotation:
    """Validate a decoded annotation JSON object.

    Raises
    ------
    AnnotationError
        Wrong schema version, unknown or missing fields, bad types or values; the message
        names ``source`` and the field.
    """
    if not isinstance(obj, dict):
        raise AnnotationError(source, "an annotation must be a JSON object", _FIX)
    schema = obj.get("schema")
    if schema != SCHEMA_VERSION:
        raise AnnotationError(
            source,
            f"schema version {schema!r} is not supported (this pipeline reads {SCHEMA_VERSION})",
            "re-save it with this version of the annotation UI",
        )
    known = {"schema", *Annotation.__dataclass_fields__}
    unknown = sorted(set(obj) - known)
    if unknown:
        raise AnnotationError(source, f"unknown field(s) {', '.join(unknown)}", _FIX)
    for key in ("exemplar_id", "library"):
        if not isinstance(obj.get(key), str) or not ID_PATTERN.match(obj[key]):
            raise AnnotationError(
                source, f"{key} must be a plain name (letters, digits, ._-)", _FIX
            )
    mode = obj.get("mode", "endpoints")
    if mode not in MODES:
        raise AnnotationError(source, f"mode must be one of {', '.join(MODES)}, not {mode!r}", _FIX)
    status = obj.get("status", "todo")
    if status not in STATUSES:
        raise AnnotationError(source, f"status must be one of {', '.join(STATUSES)}", _FIX)
    start = None if obj.get("start") is None else _point(obj["start"], "start", source)
    end = None if obj.get("end") is None else _point(obj["end"], "end", source)
    spine = None
    if obj.get("spine") is not None:
        if not isinstance(obj["spine"], list) or len(obj["spine"]) < 2:
            raise AnnotationError(source, "spine must be a list of at least two points", _FIX)
        spine = tuple(_point(p, f"spine[{k}]", source) for k, p in enumerate(obj["spine"]))
    if mode == "endpoints" and status == "accepted" and (start is None or end is None):
        raise AnnotationError(source, "an accepted endpoints annotation needs start and end", _FIX)
    if mode == "spine" and status == "accepted" and spine is None:
        raise AnnotationError(source, "an accepted spine annotation needs a spine", _FIX)
    edits = []
    if not isinstance(obj.get("mask_edits") or [], list):
        raise AnnotationError(source, "mask_edits must be a list of edits", _FIX)
    for k, edit in enumerate(obj.get("mask_edits") or []):
        if not isinstance(edit, dict) or edit.get("op") not in MASK_OPS:
            raise AnnotationError(source, f"mask_edits[{k}].op must be add or erase", _FIX)
        radius = edit.get("radius_px")
        if not isinstance(radius, int | float) or not 0 < radius <= 200:
            raise AnnotationError(source, f"mask_edits[{k}].radius_px must be in (0, 200]", _FIX)
        points = edit.get("points")
        if not isinstance(points, list) or not points:
            raise AnnotationError(source, f"mask_edits[{k}].points must be a list of points", _FIX)
        edits.append(
            MaskEdit(
                edit["op"],
                float(radius),
                tuple(_point(p, f"mask_edits[{k}].points", source) for p in points),
            )
        )
    foreground = obj.get("foreground")
    if foreground not in (None, "a", "b"):
        raise AnnotationError(source, "foreground must be null, 'a' or 'b'", _FIX)
    revision = obj.get("revision", 0)
    if not isinstance(revision, int) or isinstance(revision, bool) or not 0 <= revision < 2**53:
        raise AnnotationError(source, "revision must be a non-negative integer", _FIX)
    for key in ("comment", "annotator"):
        if not isinstance(obj.get(key, ""), str) or len(obj.get(key, "")) > 2000:
            raise AnnotationError(source, f"{key} must be text (at most 2000 characters)", _FIX)
    return Annotation(
        exemplar_id=obj["exemplar_id"],
        library=obj["library"],
        mode=mode,
        start=start,
        end=end,
        spine=spine,
        status=status,
        comment=obj.get("comment", ""),
        mask_edits=tuple(edits),
        foreground=foreground,
        revision=revision,
        annotator=obj.get("annotator", ""),
    )


def annotation_path(root: Path, library: str, exemplar_id: str) -> Path:
    """``<root>/<library>/<exemplar_id>.json`` (names validated: no path traversal)."""
    for name in (library, exemplar_id):
        if not ID_PATTERN.match(name):
            raise ValueError(f"{name!r} is not a valid library or exemplar name")
    return Path(root) / library / f"{exemplar_id}.json"


def load_annotation(path: Path) -> Annotation:
    """Read and validate one annotation file."""
    path = Path(path)
    try:
        obj = json.loads(path.read_bytes())
    except json.JSONDecodeError as exc:
        raise AnnotationError(path, f"not valid JSON ({exc.msg}, line {exc.lineno})", _FIX) from exc
    except (UnicodeDecodeError, RecursionError) as exc:
        raise AnnotationError(path, "not UTF-8 JSON of a sane depth", _FIX) from exc
    annotation = parse_annotation(obj, str(path))
    if annotation.exemplar_id != path.stem:
        raise AnnotationError(
            path, f"exemplar_id {annotation.exemplar_id!r} does not match the file name", _FIX
        )
    return annotation


def save_annotation(path: Path, annotation: Annotation) -> None:
    """Write an annotation atomically (temp file, fsync, rename)."""
    write_json_atomic(Path(path), annotation.to_json())
