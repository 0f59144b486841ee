"""Long query strokes and the preview picture of a stroke library (§3.6).

What an artist looks at before choosing a brush, and what ``eval runtime`` measures: a
1000-px line, a sine wave, a sparse and a dense zigzag and a 400-px curve, each at 0.8,
1.0 and 1.2 times the library's median thickness, with and without a pressure taper.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np

from pipeline.runtime.brush import Brush
from pipeline.runtime.canvas import Canvas

WIDTHS = (0.8, 1.0, 1.2)
"""Query widths as multiples of the library's median thickness."""
GAP = 30
"""Pixels between the preview's rows."""


def long_queries() -> list[tuple[str, np.ndarray]]:
    """The named query paths, each starting at (0, 0) of its bounding box (px)."""
    t = np.linspace(0.0, 1.0, 400)
    line = np.stack([1000 * t, np.zeros_like(t)], axis=1)
    sine = np.stack([1000 * t, 120 * np.sin(2 * np.pi * 2 * t)], axis=1)
    sparse = np.array([[0, 0], [250, 180], [500, 0], [750, 180], [1000, 0]], float)
    dense = np.stack([np.linspace(0, 1000, 21), 60.0 * (np.arange(21) % 2)], axis=1)
    angle = np.linspace(np.pi, 2 * np.pi, 200)
    curve = np.stack([130 * np.cos(angle), 104 * np.sin(angle)], axis=1)
    paths = [("line", line), ("sine", sine), ("zigzag_sparse", sparse)]
    paths += [("zigzag_dense", dense), ("curve_400", curve)]
    return [(name, p - p.min(axis=0)) for name, p in paths]


def taper(n: int) -> np.ndarray:
    """Pressure rising over the first fifth of a path, full, falling over the last fifth."""
    t = np.linspace(0.0, 1.0, n)
    return np.clip(np.minimum(t, 1.0 - t) / 0.2, 0.0, 1.0) * 0.7 + 0.3


StrokeRequest = tuple[np.ndarray, np.ndarray | None, float, str]
"""What :meth:`Brush.stroke` is asked for one row: path, pressure (None: constant), width,
colour."""


def preview_picture(
    brush: Brush,
    color="#1e1e1e",
    synthesise: Callable[[list[StrokeRequest]], Iterable] | None = None,
) -> Canvas:
    """Every long query at 1.0 × the median thickness with a taper, then the line and the
    sine wave at 0.8 and 1.2 × without: one row each, on white paper.

    ``synthesise`` makes the rows' strokes from their requests, in order (default: one
    after another with ``brush``; a release hands them to its worker processes). The
    strokes are laid in that order whoever made them, so the picture is the same.
    """
    rows = [(path, 1.0, True) for _, path in long_queries()]
    for _, path in long_queries()[:2]:
        rows += [(path, factor, False) for factor in (WIDTHS[0], WIDTHS[-1])]
    margin = int(GAP + 0.8 * brush.median_thickness)
    requests, y = [], float(margin)
    for path, factor, tapered in rows:
        width = factor * brush.median_thickness
        placed = path + np.array([margin, y + width / 2])
        requests.append((placed, taper(len(path)) if tapered else None, width, color))
        y += path[:, 1].max() + width + GAP
    canvas = Canvas(1000 + 2 * margin, int(np.ceil(y + margin - GAP)), "#ffffff")
    strokes = synthesise(requests) if synthesise else (brush.stroke(*r) for r in requests)
    for stroke in strokes:
        canvas.paint(stroke)
    return canvas
