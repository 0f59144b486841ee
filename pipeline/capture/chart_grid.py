"""Where the cells of a painted colour-compositing chart lie (dissertation §5.4).

The chart sheet (layout ``"chart"``) has one large cell; the artist paints an
``(N + 1) × (N + 1)`` grid of squares into it with a paper gutter between them: row 0 and
column 0 are the bare substrate and the N paints alone, cell ``(i, j)`` (i, j ≥ 1) is
paint j glazed over paint i. One geometry serves the capture protocol, the simulator and
the ``charts`` stage, so they cannot disagree.
"""

from __future__ import annotations

import numpy as np

from pipeline.capture.sheet import Rect

GUTTER_MM = 2.0
"""Bare paper between neighbouring cells."""
CENTRE_FRACTION = 0.5
"""The part of a cell (per side) the ``charts`` stage measures, away from pooled edges."""


def chart_pitch_mm(area: Rect, n: int) -> float:
    """Cell pitch of an N-paint chart filling the square that fits ``area``."""
    x0, y0, x1, y1 = area
    return min(x1 - x0, y1 - y0) / (n + 1)


def chart_cells_mm(area: Rect, n: int) -> list[tuple[int, int, Rect]]:
    """``(row, col, rect)`` of every cell, row-major; the grid is centred in ``area``."""
    pitch = chart_pitch_mm(area, n)
    x0, y0, x1, y1 = area
    left = x0 + (x1 - x0 - pitch * (n + 1)) / 2
    top = y0 + (y1 - y0 - pitch * (n + 1)) / 2
    half = GUTTER_MM / 2
    return [
        (
            r,
            c,
            (
                left + c * pitch + half,
                top + r * pitch + half,
                left + (c + 1) * pitch - half,
                top + (r + 1) * pitch - half,
            ),
        )
        for r in range(n + 1)
        for c in range(n + 1)
    ]


def unit_cell_points(rows: int, cols: int, row: int, col: int, samples: int = 25) -> np.ndarray:
    """Sample points ``(samples², 2)`` over a cell's centre in chart-unit coordinates.

    The chart is the unit square split into ``cols × rows`` cells; the points cover the
    central :data:`CENTRE_FRACTION` of cell ``(row, col)``.
    """
    t = (np.arange(samples) + 0.5) / samples - 0.5
    u, v = np.meshgrid(
        (col + 0.5 + CENTRE_FRACTION * t) / cols, (row + 0.5 + CENTRE_FRACTION * t) / rows
    )
    return np.stack([u.ravel(), v.ravel()], axis=1)


def unit_cell_centre(rows: int, cols: int, row: int, col: int) -> np.ndarray:
    """Corners ``(4, 2)`` (TL, TR, BR, BL) of the measured centre of a cell, chart-unit."""
    h = CENTRE_FRACTION / 2
    x0, x1 = (col + 0.5 - h) / cols, (col + 0.5 + h) / cols
    y0, y1 = (row + 0.5 - h) / rows, (row + 0.5 + h) / rows
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
