"""Paint paths from a JSON file, and the demo picture (``python -m pipeline render``).

A path file is one stroke or a list of strokes, each::

    {"points": [[x, y], ...], "pressure": [p, ...], "width": 40, "color": "#a02020",
     "shading": "exemplar", "opacity": 1.0}

optionally inside ``{"canvas": [width, height], "paper": "#ffffff", "strokes": [...]}``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pipeline.library.reader import Library
from pipeline.runtime.brush import SHADINGS, Brush, Stroke
from pipeline.runtime.canvas import Canvas, Pigment
from pipeline.runtime.colour import lab_to_hex, parse_colour
from pipeline.runtime.deco import DecoBrush, DecoStroke, open_brush
from pipeline.runtime.interaction import Interaction
from pipeline.runtime.query import check_path
from pipeline.runtime.svg import level_set, path_data, svg_document

MARGIN = 40
"""px of paper left around the strokes when a path file names no canvas."""
MAX_CANVAS_PX = 16384
"""Largest canvas side a path file may ask for (or its points imply)."""
MAX_WIDTH_PX = 2000.0
"""Widest stroke a path file may ask for."""


def read_path_file(path: Path) -> dict:
    """The strokes and canvas of a path file, checked, or a ValueError naming what is wrong.

    Returns ``{"strokes": [...], "canvas": (width, height) or None, "paper": colour}``, each
    stroke ``{"points": (m, 2), "pressure": (m,), "width": px or None, "color", "shading",
    "opacity"}`` with every value of the right type and range (:func:`check_path`'s points
    and pressure).
    """
    try:
        spec = json.loads(Path(path).read_bytes())
    except (OSError, ValueError, RecursionError) as exc:
        raise ValueError(f"{path}: not a readable JSON path file ({exc})") from exc
    if isinstance(spec, dict) and "strokes" in spec:
        strokes, canvas, paper = spec["strokes"], spec.get("canvas"), spec.get("paper", "#ffffff")
    else:
        strokes, canvas, paper = spec if isinstance(spec, list) else [spec], None, "#ffffff"
    if not isinstance(strokes, list) or not strokes:
        raise ValueError(f"{path}: 'strokes' must be a list of strokes")
    parse_colour(paper)
    return {
        "strokes": [check_stroke(s, f"{path}: stroke {k}") for k, s in enumerate(strokes)],
        "canvas": None if canvas is None else _canvas(canvas, path),
        "paper": paper,
    }


def _canvas(canvas: object, path: Path) -> tuple[int, int]:
    if (
        not isinstance(canvas, list)
        or len(canvas) != 2
        or not all(isinstance(v, int) and 1 <= v <= MAX_CANVAS_PX for v in canvas)
    ):
        raise ValueError(f"{path}: canvas must be [width, height] in px, 1-{MAX_CANVAS_PX}")
    return canvas[0], canvas[1]


def check_stroke(stroke: object, where: str) -> dict:
    """One stroke of a path file, its values checked (:meth:`Brush.stroke`'s arguments)."""
    if not isinstance(stroke, dict) or "points" not in stroke:
        raise ValueError(f"{where}: every stroke needs 'points' ([[x, y], ...])")
    try:
        points = np.asarray(stroke["points"], np.float64)
        pressure = stroke.get("pressure")
        pressure = None if pressure is None else np.asarray(pressure, np.float64)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"{where}: points and pressure must be numbers") from exc
    try:
        points, pressure = check_path(points, pressure)
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None
    width = stroke.get("width")
    if width is not None and (
        isinstance(width, bool)
        or not isinstance(width, int | float)
        or not 0 < width <= MAX_WIDTH_PX
    ):
        raise ValueError(f"{where}: width must be a number of px in (0, {MAX_WIDTH_PX:g}]")
    color = stroke.get("color", "#1e1e1e")
    try:
        parse_colour(color)
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None
    shading = stroke.get("shading", "exemplar")
    if shading not in SHADINGS:
        raise ValueError(f"{where}: shading must be one of {', '.join(SHADINGS)}")
    opacity = stroke.get("opacity", 1.0)
    if isinstance(opacity, bool) or not isinstance(opacity, int | float) or not 0 < opacity <= 1:
        raise ValueError(f"{where}: opacity must be a number in (0, 1]")
    return {
        "points": points,
        "pressure": pressure,
        "width": None if width is None else float(width),
        "color": color,
        "shading": shading,
        "opacity": float(opacity),
    }


def render_paths(library: Library, spec: dict) -> tuple[Canvas, list[Stroke]]:
    """Paint every stroke of a path spec (:func:`read_path_file`) with one library's brush
    (a decorative library's with DecoBrush, §4.5); the canvas and the strokes painted."""
    brush = open_brush(library)
    if spec["canvas"] is None:
        points = np.concatenate([s["points"] for s in spec["strokes"]])
        reach = MARGIN + brush.median_thickness
        width, height = np.clip(np.ceil(points.max(axis=0) + reach), 1, None).astype(int)
    else:
        width, height = spec["canvas"]
    canvas = Canvas(width, height, spec["paper"])
    strokes = []
    for s in spec["strokes"]:
        strokes.append(
            brush.stroke(s["points"], s["pressure"], s["width"], s["color"], s["shading"])
        )
        canvas.paint(strokes[-1], opacity=s["opacity"])
    return canvas, strokes


def strokes_svg(strokes: list[Stroke], canvas: Canvas, opacity: list[float] | None = None) -> str:
    """The strokes as an SVG of the canvas's size: each one's outline (a decorative
    stroke's SDF level set, any other's coverage at one half) filled with the median of
    its solid colour, at its ``opacity`` (1 each by default)."""
    layers = []
    for stroke, alpha in zip(strokes, opacity or [1.0] * len(strokes), strict=True):
        field = stroke.sdf if isinstance(stroke, DecoStroke) else 0.5 - stroke.coverage
        solid = stroke.pixel_solid if len(stroke.pixel_solid) else stroke.solid_elsewhere[None]
        colour = lab_to_hex(np.median(np.asarray(solid), axis=0))
        layers.append((path_data(level_set(field), stroke.origin), colour, alpha))
    height, width = canvas.Lab.shape[:2]
    return svg_document(layers, width, height, lab_to_hex(canvas.paper))


def _wave(x0: float, x1: float, y: float, amplitude: float, turns: float, n: int = 120):
    t = np.linspace(0.0, 1.0, n)
    points = np.stack([x0 + (x1 - x0) * t, y + amplitude * np.sin(2 * np.pi * turns * t)], axis=1)
    pressure = 0.35 + 0.65 * np.sin(np.pi * t) ** 0.6
    return points, pressure


def demo_picture(
    brushes: dict[str, Library],
    pigment: Library | None,
    smear: Library | None = None,
    smudge: Library | None = None,
    pen: Library | None = None,
    decorative: tuple[Library, ...] = (),
) -> Canvas:
    """A small picture: strokes from two or three media, a glaze composited by the KM
    model, a stroke smeared across the others and a smudge; with a pen library, a row
    below: one mouse-drawn path (no pressure) painted with the pressure the pen library's
    artist would have used (HelpingHand, §2.5) beside the same path at constant pressure.

    ``brushes`` maps a name to a stroke library: the first paints the two upper waves, the
    second the two lower ones, a third (the real scan's library) the third upper wave.
    Each ``decorative`` library paints one pattern (DecoBrush, §4.5) in a row at the
    bottom.
    """
    height = 800 + (120 if pen is not None else 0) + (150 if decorative else 0)
    canvas = Canvas(1200, height, "#fbfaf6")
    libraries = list(brushes.values())
    a, b = Brush(libraries[0]), Brush(libraries[1])
    third = Brush(libraries[2]) if len(libraries) > 2 else a
    for k, (colour, brush) in enumerate(
        zip(("#1c3d8c", "#a3261d", "#2e6b34"), (a, a, third), strict=True)
    ):
        points, pressure = _wave(120, 1080, 170 + 120 * k, 40 + 15 * k, 0.6 + 0.3 * k)
        canvas.paint(brush.stroke(points, pressure, width=60, color=colour))
    for k, colour in enumerate(("#d08a1a", "#5a2d82")):
        points, pressure = _wave(160, 1040, 520 + 130 * k, 50, 1.0 + 0.5 * k)
        canvas.paint(b.stroke(points, pressure, width=70, color=colour))
    if pigment is not None:
        glaze = Pigment(pigment, "km")
        chart = pigment.pigment_model("km")["chart"]
        yellowest = int(np.argmax(np.array(chart["B"])[:, 2]))  # largest b*: the yellowest paint
        colour = ("lab", *chart["B"][yellowest])
        points = np.array([[600.0, 80.0], [640.0, 400.0], [600.0, 740.0]])
        stroke = a.stroke(
            points, np.array([0.8, 1.0, 0.8]), width=150, color=colour, shading="flat"
        )
        canvas.paint(stroke, glaze)
    if smear is not None:  # a red stroke drags the blue and green waves' paint along
        points = np.array([[230.0, 60.0], [300.0, 300.0], [330.0, 480.0]])
        canvas.paint(a.stroke(points, width=55, color="#b3202a"), smear=Interaction(smear))
    if smudge is not None:  # a finger across the two lower waves
        points = np.array([[900.0, 420.0], [930.0, 600.0], [950.0, 760.0]])
        canvas.smudge(points, Interaction(smudge), width=60)
    if pen is not None:
        from pipeline.runtime.hand import Hand

        hand = Hand(pen)
        for x0, given in ((110.0, hand), (650.0, None)):
            t = np.linspace(0.0, 1.0, 160)
            loops = np.stack(
                [x0 + 420 * t - 45 * np.cos(4 * np.pi * t), 845 - 38 * np.sin(4 * np.pi * t)],
                axis=1,
            )
            canvas.paint(a.stroke(loops, width=26, color="#1e1e1e", hand=given))
    colours = ("#2e5b2a", "#6a2c1a", "#1d3557")
    for k, library in enumerate(decorative):
        x0 = 80 + k * 1040 / max(len(decorative), 1)
        t = np.linspace(0.0, 1.0, 80)
        points = np.stack([x0 + 300 * t, height - 75 + 22 * np.sin(2 * np.pi * t)], axis=1)
        deco = DecoBrush(library)
        canvas.paint(deco.stroke(points, width=0.9 * deco.median_thickness, color=colours[k % 3]))
    return canvas
