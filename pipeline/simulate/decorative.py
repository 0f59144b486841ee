"""Structured decorative strokes with a known main branch (dissertation §4.4).

DecoBrush exemplars are "patterns" along a path: a main branch of varying width with
leaves and curls growing off it. The simulator draws the main branch like a single stroke
(:func:`pipeline.simulate.strokes.random_stroke`) and attaches 2–4 side elements — leaves
(a swelling and tapering arc) and curls (a thin arc turning ~270°) — at random arc
positions on alternating sides. Only the main branch is the spine truth (§4.4.2: the user
clicks its two end points).
"""

from __future__ import annotations

import numpy as np

from pipeline.capture.sheet import Rect
from pipeline.simulate.strokes import SPINE_STEP_MM, StrokeGeometry, random_stroke


def _arc(origin: np.ndarray, heading: float, turn: float, length: float) -> np.ndarray:
    """A circular arc (constant turning) from ``origin``, sampled every SPINE_STEP_MM."""
    n = max(int(length / SPINE_STEP_MM), 2)
    s = np.linspace(0.0, length, n)
    angle = heading + turn * s / length
    step = np.stack([np.cos(angle), np.sin(angle)], axis=1) * (length / (n - 1))
    return origin + np.concatenate([[np.zeros(2)], np.cumsum(step[1:], axis=0)])


def decorative_stroke(
    rng: np.random.Generator, cell: Rect, width_range_mm: tuple[float, float]
) -> tuple[StrokeGeometry, tuple[StrokeGeometry, ...]]:
    """A main branch inside ``cell`` and its side elements (leaves and curls)."""
    main = random_stroke(rng, cell, width_range_mm)
    spine = main.spine_mm
    tangent = np.gradient(spine, axis=0)
    extras = []
    n_side = int(rng.integers(2, 5))
    positions = np.sort(rng.uniform(0.2, 0.8, n_side))
    side = float(rng.choice([-1.0, 1.0]))
    for position in positions:
        k = int(position * (len(spine) - 1))
        heading = np.arctan2(tangent[k, 1], tangent[k, 0]) + side * np.radians(rng.uniform(40, 65))
        if rng.uniform() < 0.6:
            length = rng.uniform(5.0, 8.0)
            curve = _arc(spine[k], heading, side * rng.uniform(-0.4, 0.4), length)
            t = np.linspace(0.0, 1.0, len(curve))
            pressure = np.clip(np.sin(np.pi * np.clip(t * 1.05, 0, 1)) ** 0.8, 0.05, 1.0)
            width = rng.uniform(0.8, 1.0) * main.width_mm
        else:
            length = rng.uniform(8.0, 12.0)
            curve = _arc(spine[k], heading, side * np.radians(rng.uniform(220, 300)), length)
            pressure = np.linspace(1.0, 0.5, len(curve))
            width = rng.uniform(0.35, 0.5) * main.width_mm
        extras.append(StrokeGeometry(spine_mm=curve, pressure=pressure, width_mm=float(width)))
        side = -side
    return main, tuple(extras)
