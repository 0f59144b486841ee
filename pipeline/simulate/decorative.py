"""Structured decorative strokes with a known main branch and ornaments (dissertation §4.4).

DecoBrush exemplars are "patterns" along a path (Fig. 4.2): a main branch with ornaments
that follow one consistent design. A library is drawn in one :data:`STYLES` entry:

- ``vine``: a thin stem with one-sided leaves (swelling and tapering arcs) on alternating
  sides and a curl at its end;
- ``scroll``: a main line of strongly varying width with a spiral at both ends;
- ``chain``: a thin line threaded through rings spaced evenly along it (each ring cut in
  two by the line).

Only the main branch is the spine truth (§4.4.2: the user clicks its two end points); the
ornaments are recorded beside it: their kind, where they leave the main branch and their
tip (a ring's centre), in mm.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from pipeline.capture.sheet import Rect
from pipeline.simulate.strokes import SPINE_STEP_MM, StrokeGeometry, random_stroke

REACH_MM = 7.0
"""How far ornaments reach beyond the main branch: the branch keeps this far from a cell's
edge."""

Ornament = dict
"""``{"kind": leaf | curl | spiral | ring, "at_mm": [x, y], "tip_mm": [x, y]}``."""


def _curve(origin: np.ndarray, heading: np.ndarray, length: float, exponent: float) -> np.ndarray:
    """A curve from ``origin``: its heading goes ``heading[0] → heading[1]`` along its arc
    length as ``(s / length) ** exponent`` (1: a circular arc, 2: a spiral tightening)."""
    n = max(int(length / SPINE_STEP_MM), 2)
    s = np.linspace(0.0, 1.0, n)
    angle = heading[0] + (heading[1] - heading[0]) * s**exponent
    step = np.stack([np.cos(angle), np.sin(angle)], axis=1) * (length / (n - 1))
    return origin + np.concatenate([[np.zeros(2)], np.cumsum(step[1:], axis=0)])


def _heading(vector: np.ndarray) -> float:
    return float(np.arctan2(vector[1], vector[0]))


def _ornament(kind: str, at: np.ndarray, tip: np.ndarray) -> Ornament:
    return {"kind": kind, "at_mm": np.round(at, 6).tolist(), "tip_mm": np.round(tip, 6).tolist()}


def _main(rng: np.random.Generator, cell: Rect, widths: tuple[float, float]) -> StrokeGeometry:
    x0, y0, x1, y1 = cell
    inner = (x0 + REACH_MM, y0 + REACH_MM, x1 - REACH_MM, y1 - REACH_MM)
    return random_stroke(rng, inner, widths)


def _vine(rng, cell, width_range_mm):
    """A stem, 3–4 leaves on alternating sides, a curl at the end."""
    stem = _main(rng, cell, (0.45 * width_range_mm[0], 0.55 * width_range_mm[1]))
    stem = StrokeGeometry(stem.spine_mm, np.clip(stem.pressure, 0.7, 1.0), stem.width_mm)
    spine = stem.spine_mm
    tangent = np.gradient(spine, axis=0)
    extras, ornaments = [], []
    n_leaves = int(rng.integers(3, 5))
    positions = np.linspace(0.15, 0.7, n_leaves) + rng.uniform(-0.03, 0.03, n_leaves)
    side = float(rng.choice([-1.0, 1.0]))
    for position in positions:
        k = int(position * (len(spine) - 1))
        heading = _heading(tangent[k]) + side * np.radians(rng.uniform(35, 55))
        bend = side * rng.uniform(0.2, 0.5)
        leaf = _curve(spine[k], np.array([heading, heading - bend]), rng.uniform(5.5, 7.5), 1.0)
        t = np.linspace(0.0, 1.0, len(leaf))
        pressure = np.clip(np.sin(np.pi * t) ** 0.7, 0.05, 1.0)
        extras.append(StrokeGeometry(leaf, pressure, float(rng.uniform(2.2, 2.8) * stem.width_mm)))
        ornaments.append(_ornament("leaf", spine[k], leaf[-1]))
        side = -side
    end = _heading(tangent[-1])
    turn = side * np.radians(rng.uniform(330, 420))
    curl = _curve(spine[-1], np.array([end, end + turn]), rng.uniform(9.0, 11.0), 1.6)
    extras.append(StrokeGeometry(curl, np.linspace(1.0, 0.55, len(curl)), stem.width_mm))
    ornaments.append(_ornament("curl", spine[-1], curl[-1]))
    return stem, tuple(extras), ornaments


def _scroll(rng, cell, width_range_mm):
    """A main line swelling to twice its ends' width, a spiral at both ends."""
    main = _main(rng, cell, width_range_mm)
    spine = main.spine_mm
    t = np.linspace(0.0, 1.0, len(spine))
    swell = 0.35 + 0.65 * np.sin(np.pi * np.clip((t - rng.uniform(-0.1, 0.1)), 0, 1)) ** 1.5
    main = StrokeGeometry(spine, np.clip(swell, 0.3, 1.0), main.width_mm)
    tangent = np.gradient(spine, axis=0)
    extras, ornaments = [], []
    sides = (1.0, -1.0) if rng.uniform() < 0.5 else (1.0, 1.0)  # an S- or a C-scroll
    for origin, heading, side in (
        (spine[0], _heading(-tangent[0]), sides[0]),
        (spine[-1], _heading(tangent[-1]), sides[1]),
    ):
        turn = side * np.radians(rng.uniform(380, 460))
        spiral = _curve(origin, np.array([heading, heading + turn]), rng.uniform(11, 14), 1.7)
        pressure = np.linspace(1.0, 0.6, len(spiral))
        extras.append(StrokeGeometry(spiral, pressure, 0.35 * main.width_mm))
        ornaments.append(_ornament("spiral", origin, spiral[-1]))
    return main, tuple(extras), ornaments


def _chain(rng, cell, width_range_mm):
    """A thin line threaded through rings every 7.5–9.5 mm."""
    line = _main(rng, cell, (0.3 * width_range_mm[0], 0.35 * width_range_mm[1]))
    line = StrokeGeometry(line.spine_mm, np.full(len(line.spine_mm), 1.0), line.width_mm)
    spine = line.spine_mm
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(spine, axis=0), axis=1))])
    pitch = rng.uniform(7.5, 9.5)
    radius = rng.uniform(2.5, 2.9)
    count = max(int((arc[-1] - 2 * radius) / pitch), 1)
    offset = 0.5 * (arc[-1] - (count - 1) * pitch)
    extras, ornaments = [], []
    for j in range(count):
        k = int(np.searchsorted(arc, offset + j * pitch))
        k = min(k, len(spine) - 1)
        angle = np.linspace(0.0, 2 * np.pi, max(int(2 * np.pi * radius / SPINE_STEP_MM), 8))
        ring = spine[k] + radius * np.stack([np.cos(angle), np.sin(angle)], axis=1)
        extras.append(StrokeGeometry(ring, np.ones(len(ring)), 0.8 * line.width_mm))
        ornaments.append(_ornament("ring", spine[k], spine[k]))
    return line, tuple(extras), ornaments


STYLES: dict[
    str,
    Callable[
        [np.random.Generator, Rect, tuple[float, float]],
        tuple[StrokeGeometry, tuple[StrokeGeometry, ...], list[Ornament]],
    ],
] = {"vine": _vine, "scroll": _scroll, "chain": _chain}
"""Decorative style → the function drawing one pattern of it in a cell (Fig. 4.2)."""


def decorative_stroke(
    rng: np.random.Generator, cell: Rect, width_range_mm: tuple[float, float], style: str
) -> tuple[StrokeGeometry, tuple[StrokeGeometry, ...], list[Ornament]]:
    """A main branch inside ``cell``, its ornaments' strokes and their truth, in ``style``."""
    if style not in STYLES:
        raise ValueError(f"unknown decorative style {style!r}; choose one of {', '.join(STYLES)}")
    return STYLES[style](rng, cell, width_range_mm)
