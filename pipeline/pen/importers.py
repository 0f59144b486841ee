"""Existing pen recordings → docs/formats/pen.md recordings (``python -m pipeline pen import``).

- **HelpingHand ``.cyn``** (text, one sample per line, ``#`` comments, spaces, tabs or
  commas): ``stroke time x y pressure rotation tiltX tiltY`` with x, y in 0–1 of the
  surface, pressure 0–1, rotation in degrees, tiltX and tiltY in −1…1: the pen axis's x
  and y components, so tilt_x = atan2(tiltX, sqrt(1 − tiltX² − tiltY²)) (Pointer Events'
  angle between the pen and the y–z plane). A new stroke starts where ``stroke`` changes.
- **Wacom ``.svc``** (SVC2004): a first line with the number of samples, then per line
  ``x y time pen-down azimuth altitude pressure`` (azimuth and altitude in degrees,
  pressure 0–1023; tablet units, y up), or ``x y time pen-down`` without pose. Strokes are
  the runs of pen-down samples; x, y become px by ``px_per_unit``, y flipped to point down.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from pipeline.formats.pen import SCHEMA_VERSION, RecordingError, parse_recording

FORMATS = (".cyn", ".svc")
MAX_BYTES = 64 << 20


def _rows(text: str, where: str, widths: tuple[int, ...]) -> np.ndarray:
    rows = []
    for number, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        fields = re.split(r"[\s,;]+", line)
        if rows and len(fields) != len(rows[0]):
            raise RecordingError(
                f"{where}:{number}",
                f"{len(fields)} fields where the lines before have {len(rows[0])}",
                "give every sample the same fields",
            )
        if len(fields) not in widths:
            raise RecordingError(
                f"{where}:{number}",
                f"{len(fields)} fields where {' or '.join(map(str, widths))} are expected",
                "give the file in its format (see docs/formats/pen.md, importing)",
            )
        try:
            rows.append([float(v) for v in fields])
        except ValueError:
            raise RecordingError(
                f"{where}:{number}", "a field that is not a number", "fix or drop the line"
            ) from None
    if not rows:
        raise RecordingError(where, "holds no samples", "give a recording with strokes")
    table = np.array(rows, np.float64)
    if not np.all(np.isfinite(table)):
        raise RecordingError(where, "holds a value that is not finite", "fix the file")
    return table


def _tilt_from_components(cx: np.ndarray, cy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    cz = np.sqrt(np.clip(1.0 - cx * cx - cy * cy, 1e-6, 1.0))
    return np.rad2deg(np.arctan2(cx, cz)), np.rad2deg(np.arctan2(cy, cz))


def _tilt_from_angles(azimuth_deg: np.ndarray, altitude_deg: np.ndarray):
    az, alt = np.deg2rad(azimuth_deg), np.deg2rad(np.clip(altitude_deg, 0.5, 90.0))
    return (
        np.rad2deg(np.arctan(np.cos(az) / np.tan(alt))),
        np.rad2deg(np.arctan(np.sin(az) / np.tan(alt))),
    )


def _stroke(t, x, y, pressure=None, tilt=None, twist=None, altitude=None, azimuth=None) -> dict:
    def listed(values):
        return None if values is None else [round(float(v), 6) for v in values]

    return {
        "pointer_type": "pen",
        "t": listed(t),
        "x": listed(x),
        "y": listed(y),
        "pressure": listed(pressure),
        "tilt_x": listed(None if tilt is None else tilt[0]),
        "tilt_y": listed(None if tilt is None else tilt[1]),
        "twist": listed(twist),
        "altitude": listed(altitude),
        "azimuth": listed(azimuth),
    }


def read_cyn(text: str, where: str, surface: tuple[float, float]) -> list[dict]:
    """The strokes of a ``.cyn`` recording (surface: px of the 0–1 range)."""
    table = _rows(text, where, (8,))
    index, t, x, y, pressure, rotation, cx, cy = table.T
    if np.any((x < 0) | (x > 1) | (y < 0) | (y > 1)):
        raise RecordingError(where, "x or y outside 0–1", "give .cyn positions in 0–1")
    if np.any((pressure < 0) | (pressure > 1)) or np.any(np.abs(table[:, 6:]) > 1):
        raise RecordingError(where, "pressure outside 0–1 or tilt outside −1…1", "fix the file")
    cuts = np.flatnonzero(np.diff(index) != 0) + 1
    strokes = []
    for rows in np.split(np.arange(len(table)), cuts):
        tilt = _tilt_from_components(cx[rows], cy[rows])
        strokes.append(
            _stroke(
                t[rows] - t[0],
                x[rows] * surface[0],
                y[rows] * surface[1],
                pressure[rows],
                tilt,
                np.mod(rotation[rows], 360.0),
            )
        )
    return strokes


def read_svc(text: str, where: str, px_per_unit: float) -> tuple[list[dict], tuple[float, float]]:
    """The strokes of an ``.svc`` recording, and the surface (px) they span."""
    lines = text.splitlines()
    first = next((k for k, line in enumerate(lines) if line.strip()), None)
    count = None if first is None else re.fullmatch(r"[ \t]*([0-9]+)[ \t]*", lines[first])
    if count is not None:
        declared = int(count.group(1))
        lines[first] = "#"  # the count line; the others keep their numbers in errors
        held = sum(1 for line in lines if line.split("#", 1)[0].strip())
        if declared != held:
            raise RecordingError(
                where, f"declares {declared} samples but holds {held}", "fix the count"
            )
    table = _rows("\n".join(lines), where, (4, 7))
    x, y, t, down = table[:, 0], table[:, 1], table[:, 2], table[:, 3] > 0
    top = float(y.max())
    px, py = (x - x.min()) * px_per_unit, (top - y) * px_per_unit
    strokes = []
    cuts = np.flatnonzero(np.diff(down.astype(int)) != 0) + 1
    for rows in np.split(np.arange(len(table)), cuts):
        if not down[rows[0]]:
            continue
        pose = {}
        if table.shape[1] == 7:
            azimuth, altitude, pressure = table[rows, 4], table[rows, 5], table[rows, 6]
            pose = {
                "pressure": np.clip(pressure / 1023.0, 0, 1),
                "tilt": _tilt_from_angles(azimuth, altitude),
                "altitude": np.deg2rad(np.clip(altitude, 0, 90)),
                "azimuth": np.deg2rad(np.mod(azimuth, 360)),
            }
        strokes.append(_stroke(t[rows] - t[0], px[rows], py[rows], **pose))
    surface = (max(float(px.max()), 1.0), max(float(py.max()), 1.0))
    return strokes, surface


def import_recording(
    file: Path,
    artist: str,
    surface: tuple[float, float] = (2000.0, 2000.0),
    px_per_unit: float = 0.1,
) -> dict:
    """A validated docs/formats/pen.md recording of ``file`` (page = its stem).

    Raises
    ------
    RecordingError
        An unknown suffix, an unreadable or malformed file.
    """
    where = str(file)
    suffix = file.suffix.lower()
    if suffix not in FORMATS:
        raise RecordingError(where, f"unknown pen format {suffix!r}", "give .cyn or .svc files")
    try:
        if file.stat().st_size > MAX_BYTES:
            raise RecordingError(where, "larger than 64 MiB", "split the recording")
        text = file.read_text(encoding="utf-8", errors="strict")
    except (OSError, UnicodeDecodeError) as exc:
        raise RecordingError(where, f"unreadable ({exc})", "give a text recording") from None
    if suffix == ".cyn":
        strokes = read_cyn(text, where, surface)
    else:
        strokes, surface = read_svc(text, where, px_per_unit)
    page = re.sub(r"[^A-Za-z0-9._-]", "_", file.stem)[:120]
    page = page if page[:1].isalnum() else f"page{page}"
    obj = {
        "schema": SCHEMA_VERSION,
        "artist": artist,
        "page": page,
        "prompt": "",
        "source": suffix[1:],
        "surface": [float(surface[0]), float(surface[1])],
        "revision": 0,
        "strokes": strokes,
    }
    parse_recording(obj, where)
    return obj
