"""A painting: the log of strokes that replays to its picture (docs/formats/painting.md).

A painting names the canvas (size, paper), the libraries it was painted with (each by
name, version and manifest sha256) and its strokes in the order they were laid, each with
its tool and everything the tool needs. Replaying the log with the same libraries gives
the same pixels, so the studio's canvas, ``render --painting`` and a PNG export are the
same bytes. :func:`parse_painting` checks everything a file or a request may hold;
:func:`open_libraries` refuses a library that is not released or not the one painted with.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from scipy.ndimage import distance_transform_edt

from pipeline.library.reader import Library, load
from pipeline.runtime.canvas import Canvas, Pigment
from pipeline.runtime.colour import parse_colour
from pipeline.runtime.deco import DecoBrush, open_brush, scribble_mask
from pipeline.runtime.hand import Hand
from pipeline.runtime.interaction import Interaction
from pipeline.runtime.render import check_stroke
from pipeline.runtime.tilt import tilt_widening

SCHEMA = 1
MAX_CANVAS_PX = 8192
MAX_STROKES = 20000
MAX_POINTS = 20000
"""Points one stroke may hold (a 10-second pen stroke at 240 Hz holds 2400)."""
STROKE_KINDS = ("shape", "decorative")
TOOLS = {
    "brush": STROKE_KINDS,
    "glaze": STROKE_KINDS,
    "smear": STROKE_KINDS,
    "smudge": ("smudge",),
    "eraser": STROKE_KINDS,
}
"""Tool → the kinds of library its ``library`` may be; a glaze's ``pigment`` is a pigment
library, a smear's ``smear`` a smear library; an eraser lays the paper's colour inside the
outline of a stroke of its library (:func:`eraser_coverage`)."""
PIGMENT_METHODS = ("km", "rbf", "alpha")
POINTERS = ("pen", "mouse", "touch")
"""What drew a stroke (Pointer Events' pointerType): a mouse's or finger's pressure is a
taper the page chose, a pen's its own."""
POSE_RANGES = {"tilt_x": (-90.0, 90.0), "tilt_y": (-90.0, 90.0), "twist": (0.0, 360.0)}
"""A pen stroke's tilt and twist per point (Pointer Events' tiltX, tiltY, twist, degrees):
tilt widens the mark where the stroke asks for it (``tilt_widens``); twist is recorded."""
REFINE_MODES = ("add", "erase")
MAX_REFINEMENTS = 64
MAX_SCRIBBLE_PX = 200.0
"""A refinement (§4.5.5) of a decorative stroke: ``{"mode": "add" | "erase", "points":
[[x, y], ...], "width": px}``, a scribble where the pattern gains or loses ink; a stroke
holds at most :data:`MAX_REFINEMENTS`, applied in order."""
NAME = re.compile(r"^[a-z0-9][a-z0-9_-]{0,63}$")
VERSION = re.compile(r"^\d{1,4}\.\d{1,4}\.\d{1,4}$")
SHA256 = re.compile(r"^[0-9a-f]{64}$")
STROKE_ID = re.compile(r"^[A-Za-z0-9_-]{1,64}$")
"""A stroke's id (the studio's, so a retried request is never painted twice)."""


class PaintingError(ValueError):
    """A painting that cannot be read or replayed; the message names the file and the fix."""


@dataclass(frozen=True)
class LibraryRef:
    """A released library as a painting names it."""

    name: str
    version: str
    manifest_sha256: str

    def to_json(self) -> dict:
        return {"name": self.name, "version": self.version, "manifest_sha256": self.manifest_sha256}


@dataclass
class Painting:
    """A canvas and its stroke log. ``strokes`` are checked dicts (:func:`_check_stroke`)."""

    width: int
    height: int
    paper: str = "#fbfaf6"
    libraries: dict[str, LibraryRef] = field(default_factory=dict)
    strokes: list[dict] = field(default_factory=list)
    revision: int = 0
    _texts: dict[int, tuple[dict, str]] = field(default_factory=dict, repr=False, compare=False)
    """Each stroke's JSON text by the stroke's id(), with the stroke (so an id is never
    taken by another while its entry lives): a checked stroke is never changed."""

    def _head(self) -> dict:
        return {
            "schema": SCHEMA,
            "revision": self.revision,
            "canvas": [self.width, self.height],
            "paper": self.paper,
            "libraries": {k: ref.to_json() for k, ref in sorted(self.libraries.items())},
        }

    def to_json(self) -> dict:
        return {**self._head(), "strokes": [stroke_json(s) for s in self.strokes]}

    def dumps(self) -> str:
        """``json.dumps(self.to_json(), sort_keys=True, separators=(",", ":"))``, the same
        text, each stroke serialised once over the painting's life (a long log is written
        again after every stroke)."""
        texts = {}
        for stroke in self.strokes:
            cached = self._texts.get(id(stroke))
            if cached is None or cached[0] is not stroke:
                cached = (stroke, _compact(stroke_json(stroke)))
            texts[id(stroke)] = cached
        self._texts = texts
        head = _compact(self._head())  # "strokes" sorts after every key of the head
        strokes = ",".join(texts[id(s)][1] for s in self.strokes)
        return f'{head[:-1]},"strokes":[{strokes}]}}'


def _compact(obj: dict) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def parse_painting(obj: object, where: str) -> Painting:
    """A painting from its JSON, every value checked, or a :class:`PaintingError`."""
    if not isinstance(obj, dict) or obj.get("schema") != SCHEMA:
        raise PaintingError(f"{where}: not a painting (schema {SCHEMA}): write it with the studio")
    canvas = obj.get("canvas")
    if (
        not isinstance(canvas, list)
        or len(canvas) != 2
        or not all(type(v) is int and 1 <= v <= MAX_CANVAS_PX for v in canvas)
    ):
        raise PaintingError(f"{where}: canvas must be [width, height], 1-{MAX_CANVAS_PX} px")
    revision = obj.get("revision", 0)
    if type(revision) is not int or revision < 0:
        raise PaintingError(f"{where}: revision must be a whole number >= 0")
    paper = obj.get("paper", "#fbfaf6")
    _check_colour(paper, f"{where}: paper")
    libraries = _libraries(obj.get("libraries", {}), where)
    strokes = obj.get("strokes", [])
    if not isinstance(strokes, list) or len(strokes) > MAX_STROKES:
        raise PaintingError(f"{where}: strokes must be a list of at most {MAX_STROKES}")
    painting = Painting(canvas[0], canvas[1], paper, libraries, [], revision)
    for k, stroke in enumerate(strokes):
        painting.strokes.append(check_painted_stroke(stroke, painting, f"{where}: stroke {k}"))
    return painting


def _check_colour(colour: object, where: str) -> None:
    try:
        parse_colour(colour)
    except (TypeError, ValueError) as exc:
        raise PaintingError(f"{where}: {exc}") from None


def _libraries(obj: object, where: str) -> dict[str, LibraryRef]:
    if not isinstance(obj, dict) or len(obj) > 64:
        raise PaintingError(f"{where}: libraries must map names to releases (at most 64)")
    refs = {}
    for key, ref in obj.items():
        if (
            not isinstance(ref, dict)
            or not isinstance(key, str)
            or key != ref.get("name")
            or not NAME.match(key)
            or not isinstance(ref.get("version"), str)
            or not VERSION.match(ref["version"])
            or not isinstance(ref.get("manifest_sha256"), str)
            or not SHA256.match(ref["manifest_sha256"])
        ):
            raise PaintingError(
                f"{where}: library {str(key)[:40]!r} must be {{name, version, manifest_sha256}}"
            )
        refs[key] = LibraryRef(key, ref["version"], ref["manifest_sha256"])
    return refs


def _one_of(value: object, options) -> bool:
    """``value`` is a string among ``options`` (a JSON list or object is never hashed)."""
    return isinstance(value, str) and value in options


def check_painted_stroke(stroke: object, painting: Painting, where: str) -> dict:
    """One stroke of a painting, checked against the painting's canvas and libraries."""
    if not isinstance(stroke, dict):
        raise PaintingError(f"{where}: a stroke is a JSON object")
    tool = stroke.get("tool")
    if not _one_of(tool, TOOLS):
        raise PaintingError(f"{where}: tool must be one of {', '.join(TOOLS)}")
    points = stroke.get("points")
    if not isinstance(points, list) or len(points) > MAX_POINTS:
        raise PaintingError(f"{where}: points must be a list of at most {MAX_POINTS} [x, y]")
    needed = {
        "library": True,
        "pigment": tool == "glaze",
        "smear": tool == "smear",
        "hand": "hand" in stroke,
    }
    for role, wanted in needed.items():
        if wanted and not _one_of(stroke.get(role), painting.libraries):
            raise PaintingError(f"{where}: {role} must name one of the painting's libraries")
    if "hand" in stroke and "pressure" in stroke:
        raise PaintingError(f"{where}: a stroke gives its pressure or names a hand, not both")
    try:
        checked = check_stroke(stroke, where)
    except ValueError as exc:
        raise PaintingError(str(exc)) from None
    stroke_id = stroke.get("id")
    if stroke_id is not None and (not isinstance(stroke_id, str) or not STROKE_ID.match(stroke_id)):
        raise PaintingError(f"{where}: id must be 1-64 letters, digits, '-' or '_'")
    pointer = stroke.get("pointer")
    if pointer is not None and not _one_of(pointer, POINTERS):
        raise PaintingError(f"{where}: pointer must be one of {', '.join(POINTERS)}")
    method = stroke.get("method", "km")
    if tool == "glaze" and not _one_of(method, PIGMENT_METHODS):
        raise PaintingError(f"{where}: method must be one of {', '.join(PIGMENT_METHODS)}")
    if tool == "smudge" and checked["width"] is None:
        raise PaintingError(f"{where}: a smudge needs a width in px")
    widens = stroke.get("tilt_widens", False)
    if not isinstance(widens, bool):
        raise PaintingError(f"{where}: tilt_widens must be true or false")
    refine = _refinements(stroke.get("refine"), tool, where)
    pose = {}
    for key, (lo, hi) in POSE_RANGES.items():
        if stroke.get(key) is None:
            continue
        values = stroke[key]
        if (
            pointer != "pen"
            or not isinstance(values, list)
            or len(values) != len(checked["points"])
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
            or not all(lo <= v <= hi for v in values)
        ):
            raise PaintingError(
                f"{where}: {key} must be a pen stroke's one value per point in {lo:g}..{hi:g}"
            )
        pose[key] = np.asarray(values, np.float64)
    return {
        **({"id": stroke_id} if stroke_id is not None else {}),
        **({"pointer": pointer} if pointer is not None else {}),
        "tool": tool,
        "library": stroke["library"],
        **({"pigment": stroke["pigment"], "method": method} if tool == "glaze" else {}),
        **({"smear": stroke["smear"]} if tool == "smear" else {}),
        **({"hand": stroke["hand"]} if "hand" in stroke else {}),
        **({"tilt_widens": True} if widens else {}),
        **({"refine": refine} if refine else {}),
        **checked,
        **pose,
    }


def _refinements(obj: object, tool: str, where: str) -> list[dict]:
    """A stroke's refinements, each checked (:data:`REFINE_MODES`)."""
    if obj is None:
        return []
    if tool != "brush" or not isinstance(obj, list) or len(obj) > MAX_REFINEMENTS:
        raise PaintingError(
            f"{where}: refine must be a brush stroke's list of at most {MAX_REFINEMENTS} scribbles"
        )
    checked = []
    for k, entry in enumerate(obj):
        here = f"{where}: refinement {k}"
        if not isinstance(entry, dict) or not _one_of(entry.get("mode"), REFINE_MODES):
            raise PaintingError(f"{here}: mode must be one of {', '.join(REFINE_MODES)}")
        width = entry.get("width")
        if isinstance(width, bool) or not isinstance(width, int | float):
            width = -1.0
        if not 1.0 <= width <= MAX_SCRIBBLE_PX:
            raise PaintingError(f"{here}: width must be 1-{MAX_SCRIBBLE_PX:g} px")
        try:
            points = check_stroke({"points": entry.get("points")}, here)["points"]
        except (ValueError, TypeError) as exc:
            raise PaintingError(str(exc)) from None
        checked.append({"mode": entry["mode"], "points": points, "width": float(width)})
    return checked


def stroke_json(stroke: dict) -> dict:
    """A checked stroke as it is written: arrays as lists, nothing the tool does not use."""
    out = {k: v for k, v in stroke.items() if k not in ("points", "pressure", *POSE_RANGES)}
    out["points"] = stroke["points"].tolist()
    if "refine" in stroke:
        out["refine"] = [{**r, "points": r["points"].tolist()} for r in stroke["refine"]]
    for key in POSE_RANGES:
        if key in stroke:
            out[key] = stroke[key].tolist()
    if not np.all(stroke["pressure"] == 1.0):
        out["pressure"] = stroke["pressure"].tolist()
    if out.get("width") is None:
        out.pop("width", None)
    if out.get("opacity") == 1.0:
        out.pop("opacity")
    return out


def open_libraries(painting: Painting, root: Path | str) -> dict[str, Library]:
    """The painting's libraries from ``root/<name>/<version>/``, each verified (checksums)
    and the very release the painting was made with (its manifest sha256)."""
    opened = {}
    for key, ref in painting.libraries.items():
        folder = Path(root) / ref.name / ref.version
        if not (folder / "library.json").is_file():
            raise PaintingError(
                f"{folder}: {ref.name} {ref.version} is not released here; release it "
                "(dvc repro) or open the painting where it is"
            )
        library = load(folder)
        if library.manifest["manifest_sha256"] != ref.manifest_sha256:
            raise PaintingError(
                f"{folder}: not the release this painting was made with (manifest sha256 "
                "differs); restore that release or repaint"
            )
        opened[key] = library
    return opened


class Painter:
    """Lays a painting's strokes on a canvas with its libraries (opened once per tool)."""

    def __init__(self, libraries: dict[str, Library]) -> None:
        self.libraries = libraries
        self._tools: dict[tuple[str, str], object] = {}

    def _tool(self, kind: str, key: str, make: Callable[[Library], object]):
        if (kind, key) not in self._tools:
            self._tools[kind, key] = make(self.libraries[key])
        return self._tools[kind, key]

    def _check_kind(self, key: str, kinds: tuple[str, ...], role: str) -> None:
        kind = self.libraries[key].kind
        if kind not in kinds:
            fix = f"pick a {kinds[0]} library"
            raise PaintingError(f"{key}: a {kind} library cannot be a {role}; {fix}")

    def apply(self, canvas: Canvas, stroke: dict) -> tuple[int, int, int, int]:
        """Lay one checked stroke on ``canvas``; return the window it may have changed,
        ``(x0, y0, x1, y1)`` clipped to the canvas.

        Raises
        ------
        PaintingError
            A library of the wrong kind for the tool, or a stroke off the canvas.
        """
        tool, key = stroke["tool"], stroke["library"]
        self._check_kind(key, TOOLS[tool], tool)
        try:
            points, width = stroke["points"], stroke["width"]
            pressure, tilt = self._pose(stroke)
            if tool == "smudge":
                smudge = self._tool("interaction", key, Interaction)
                if stroke.get("tilt_widens") and tilt is not None:
                    pressure, width = _widened(points, pressure, width, tilt)
                canvas.smudge(points, smudge, width, pressure, stroke["opacity"])
                return _path_window({**stroke, "width": width}, canvas)
            brush = self._tool("brush", key, open_brush)
            if stroke.get("tilt_widens") and tilt is not None:
                width = brush.median_thickness if width is None else width
                pressure, width = _widened(points, pressure, width, tilt)
            shading = "flat" if tool in ("glaze", "eraser") else stroke["shading"]
            color = ("lab", *canvas.paper) if tool == "eraser" else stroke["color"]
            painted = brush.stroke(points, pressure, width, color, shading)
            for refinement in stroke.get("refine", ()):
                painted = _refined(brush, painted, refinement)
            if tool == "eraser":
                painted = replace(painted, coverage=eraser_coverage(painted))
            pigment = smear = None
            if tool == "glaze":
                self._check_kind(stroke["pigment"], ("pigment",), "glaze's pigment")
                method = stroke["method"]
                make = lambda library: Pigment(library, method)  # noqa: E731
                pigment = self._tool(f"pigment-{method}", stroke["pigment"], make)
            if tool == "smear":
                self._check_kind(stroke["smear"], ("smear",), "smear's drag")
                smear = self._tool("interaction", stroke["smear"], Interaction)
            canvas.paint(painted, pigment, smear=smear, opacity=stroke["opacity"])
        except ValueError as exc:
            raise PaintingError(str(exc)) from None
        (ys, xs), _ = canvas.window(painted)
        return xs.start, ys.start, xs.stop, ys.stop

    def _pose(self, stroke: dict) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray] | None]:
        """A stroke's pressure and tilt: a pen's own, or for a mouse or finger stroke that
        names a hand the pen library's artist's along its path (HelpingHand, §2.5); no
        tilt for a stroke that has none."""
        if "hand" not in stroke:
            pen = "tilt_x" in stroke and "tilt_y" in stroke
            return stroke["pressure"], (stroke["tilt_x"], stroke["tilt_y"]) if pen else None
        self._check_kind(stroke["hand"], ("pen",), "hand")
        pose = self._tool("hand", stroke["hand"], Hand).pose(stroke["points"])
        return np.clip(pose.pressure, 0.0, 1.0), (pose.tilt_x, pose.tilt_y)


def _refined(brush, painted, refinement: dict):
    """A decorative stroke re-synthesised inside one scribble (§4.5.5)."""
    if not isinstance(brush, DecoBrush):
        raise PaintingError(
            f"{brush.library.name}: a {brush.library.kind} stroke cannot be refined; "
            "refine a decorative stroke"
        )
    mask = scribble_mask(refinement["points"], refinement["width"], painted.origin, painted.shape)
    return brush.refine(painted, **{refinement["mode"]: mask})


def _widened(points, pressure, width: float, tilt) -> tuple[np.ndarray, float]:
    """Pressure and width for a mark widened by the tool's tilt (:mod:`tilt`): the width
    × the widest widening, the pressure × each point's ÷ that, so ``width × pressure`` is
    the tilted tool's thickness (pressure stays within 0–1)."""
    widening = tilt_widening(points, *tilt)
    most = float(widening.max())
    return pressure * widening / most, width * most


ERASER_EDGE = 0.25
"""The eraser's soft edge: the outer quarter of its half-width fades to nothing, along its
sides and round its ends."""


def eraser_coverage(stroke) -> np.ndarray:
    """Full coverage inside the stroke's outline, fading over its outer ``ERASER_EDGE``: an
    eraser wipes the paint away whatever the grain of the medium it follows.

    Across the stroke the fade follows v (the signed distance across over the local
    half-thickness, so a thin stretch fades as softly as a thick one); round the ends, where
    v does not reach, it follows the distance to the outline over the widest half-width.
    """
    v = np.abs(stroke.uv[..., 1])
    known = np.isfinite(v)
    faded = np.clip((1.0 - np.where(known, v, 1.0)) / ERASER_EDGE, 0, 1)
    # Pixels the stroke covers without a v (where ribs fold at a tight bend): inside.
    across = np.where(known, faded, (stroke.coverage > 0.05).astype(np.float64))
    inside = across > 0
    depth = distance_transform_edt(np.pad(inside, 1))[1:-1, 1:-1]
    half = float(depth.max())
    if half == 0.0:
        return across
    return np.minimum(across, np.clip(depth / (ERASER_EDGE * half), 0, 1))


def _path_window(stroke: dict, canvas: Canvas) -> tuple[int, int, int, int]:
    """The pixels within the tool's width of a smudge's path, clipped to the canvas."""
    reach = stroke["width"] + 2
    lo = np.floor(stroke["points"].min(axis=0) - reach).astype(int)
    hi = np.ceil(stroke["points"].max(axis=0) + reach).astype(int)
    height, width = canvas.shape
    return max(lo[0], 0), max(lo[1], 0), min(hi[0], width), min(hi[1], height)


def replay(painting: Painting, libraries: dict[str, Library]) -> Canvas:
    """The painting's canvas: every stroke laid in order on the paper."""
    canvas = Canvas(painting.width, painting.height, painting.paper)
    painter = Painter(libraries)
    for stroke in painting.strokes:
        painter.apply(canvas, stroke)
    return canvas
