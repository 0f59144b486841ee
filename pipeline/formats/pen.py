"""A pen recording: one page of an artist's strokes with pose (§2.3, docs/formats/pen.md).

One JSON file per page, ``raw/pen/<artist>/<page>.json``::

    {
      "schema": 1,
      "artist": "ada",
      "page": "pangram-1",
      "prompt": "the quick brown fox jumps over the lazy dog",
      "source": "browser",            # browser | cyn | svc | simulator
      "surface": [1600, 1000],        # width, height of the drawing area, px
      "revision": 3,                  # +1 on every save (optimistic concurrency)
      "strokes": [
        {
          "pointer_type": "pen",      # pen | mouse | touch
          "t": [0.0, 7.1, ...],       # ms since the page began
          "x": [...], "y": [...],     # px, y down
          "pressure": [...],          # 0-1; null for mouse and touch
          "tilt_x": [...],            # degrees, -90..90 (Pointer Events tiltX); null if none
          "tilt_y": [...],            # degrees, -90..90
          "twist": [...],             # rotation about the pen's axis, degrees 0..360
          "altitude": [...],          # radians 0..pi/2 (altitudeAngle); may be null
          "azimuth": [...]            # radians 0..2pi (azimuthAngle); may be null
        }
      ]
    }

Mouse and touch strokes carry no pose (every pose field ``null``): a recording never
invents one. :func:`parse_recording` checks a decoded object and raises
:class:`RecordingError` naming the file and the field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipeline.errors import InputError
from pipeline.formats.annotation import ID_PATTERN

SCHEMA_VERSION = 1
POINTER_TYPES = ("pen", "mouse", "touch")
SOURCES = ("browser", "cyn", "svc", "simulator")
POSE_FIELDS = ("pressure", "tilt_x", "tilt_y", "twist", "altitude", "azimuth")
RANGES = {
    "pressure": (0.0, 1.0),
    "tilt_x": (-90.0, 90.0),
    "tilt_y": (-90.0, 90.0),
    "twist": (0.0, 360.0),
    "altitude": (0.0, math.pi / 2 + 1e-9),
    "azimuth": (0.0, 2 * math.pi + 1e-9),
}
MAX_STROKES = 5000
MAX_SAMPLES = 20000
"""Per stroke: more samples than a 140-Hz pen gives in over two minutes."""
MAX_COORDINATE = 1e6


class RecordingError(InputError):
    """A pen recording that does not follow docs/formats/pen.md."""


@dataclass(frozen=True)
class PenStroke:
    """One stroke: arrays of equal length; pose arrays are None where not recorded."""

    pointer_type: str
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    pose: dict[str, np.ndarray | None]

    @property
    def has_pose(self) -> bool:
        """Pressure and tilt recorded (a pen, not a mouse or a finger)."""
        return all(self.pose[k] is not None for k in ("pressure", "tilt_x", "tilt_y"))

    def to_json(self) -> dict:
        obj = {"pointer_type": self.pointer_type}
        for key in ("t", "x", "y"):
            obj[key] = [float(v) for v in getattr(self, key)]
        for key in POSE_FIELDS:
            values = self.pose[key]
            obj[key] = None if values is None else [float(v) for v in values]
        return obj


@dataclass(frozen=True)
class Recording:
    """A validated recording."""

    artist: str
    page: str
    prompt: str
    source: str
    surface: tuple[float, float]
    strokes: tuple[PenStroke, ...]
    revision: int = 0

    def to_json(self) -> dict:
        return {
            "schema": SCHEMA_VERSION,
            "artist": self.artist,
            "page": self.page,
            "prompt": self.prompt,
            "source": self.source,
            "surface": list(self.surface),
            "revision": self.revision,
            "strokes": [s.to_json() for s in self.strokes],
        }


def _fail(where: str, problem: str) -> RecordingError:
    return RecordingError(where, problem, "fix the file to follow docs/formats/pen.md")


def _numbers(values: object, where: str, name: str, n: int | None) -> np.ndarray:
    if not isinstance(values, list) or not all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in values
    ):
        raise _fail(where, f"{name} must be a list of numbers")
    if n is not None and len(values) != n:
        raise _fail(where, f"{name} has {len(values)} values, x has {n}")
    try:
        array = np.asarray(values, np.float64)
    except OverflowError:
        raise _fail(where, f"{name} holds a number beyond floating point") from None
    if not np.all(np.isfinite(array)):
        raise _fail(where, f"{name} holds a value that is not a finite number")
    return array


def _stroke(obj: object, where: str) -> PenStroke:
    if not isinstance(obj, dict):
        raise _fail(where, "a stroke must be an object")
    kind = obj.get("pointer_type")
    if kind not in POINTER_TYPES:
        raise _fail(where, f"pointer_type must be one of {', '.join(POINTER_TYPES)}")
    x = _numbers(obj.get("x"), where, "x", None)
    n = len(x)
    if not 1 <= n <= MAX_SAMPLES:
        raise _fail(where, f"a stroke needs 1 to {MAX_SAMPLES} samples, not {n}")
    y = _numbers(obj.get("y"), where, "y", n)
    t = _numbers(obj.get("t"), where, "t", n)
    if np.any(np.abs(np.concatenate([x, y])) > MAX_COORDINATE):
        raise _fail(where, f"coordinates beyond ±{MAX_COORDINATE:g} px")
    if np.any(np.diff(t) < 0):
        raise _fail(where, "t must not decrease")
    pose: dict[str, np.ndarray | None] = {}
    for key in POSE_FIELDS:
        if obj.get(key) is None:
            pose[key] = None
            continue
        if kind != "pen":
            raise _fail(where, f"a {kind} stroke has no {key} (only a pen records pose)")
        values = _numbers(obj[key], where, key, n)
        lo, hi = RANGES[key]
        if values.min() < lo or values.max() > hi:
            raise _fail(where, f"{key} must lie in {lo:g}..{hi:g}")
        pose[key] = values
    return PenStroke(kind, t, x, y, pose)


def parse_recording(obj: object, where: str) -> Recording:
    """Validate a decoded recording (``where`` names its file in errors).

    Raises
    ------
    RecordingError
        Anything docs/formats/pen.md does not allow.
    """
    if not isinstance(obj, dict):
        raise _fail(where, "a recording must be a JSON object")
    if obj.get("schema") != SCHEMA_VERSION:
        raise _fail(where, f"schema must be {SCHEMA_VERSION}")
    for key in ("artist", "page"):
        value = obj.get(key)
        if not isinstance(value, str) or not ID_PATTERN.match(value):
            raise _fail(where, f"{key} must be a name of letters, digits, '.', '_' or '-'")
    prompt = obj.get("prompt", "")
    if not isinstance(prompt, str) or len(prompt) > 2000:
        raise _fail(where, "prompt must be a text of at most 2000 characters")
    source = obj.get("source")
    if source not in SOURCES:
        raise _fail(where, f"source must be one of {', '.join(SOURCES)}")
    surface = obj.get("surface")
    if (
        not isinstance(surface, list)
        or len(surface) != 2
        or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in surface)
        or not all(0 < v <= MAX_COORDINATE for v in surface)
    ):
        raise _fail(where, "surface must be [width, height] in px")
    revision = obj.get("revision", 0)
    if not isinstance(revision, int) or isinstance(revision, bool) or revision < 0:
        raise _fail(where, "revision must be a whole number ≥ 0")
    strokes = obj.get("strokes")
    if not isinstance(strokes, list) or len(strokes) > MAX_STROKES:
        raise _fail(where, f"strokes must be a list of at most {MAX_STROKES}")
    parsed = tuple(_stroke(s, f"{where}: stroke {i}") for i, s in enumerate(strokes))
    return Recording(
        obj["artist"],
        obj["page"],
        prompt,
        source,
        (float(surface[0]), float(surface[1])),
        parsed,
        revision,
    )
