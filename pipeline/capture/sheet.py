"""The printable capture sheet: geometry in millimetres, marker ids, and rendering.

One geometry serves the printer (PDF/PNG at 300 dpi), the simulator (which paints a
photographed sheet from it) and the decoder (which rectifies onto it and samples its
reference patches), so the three can never disagree (docs/architecture.md §2).

Every sheet has six ArUco markers (DICT_4X4_50) — four corners, top and bottom centre — at
exact mm positions; their ids encode the paper and layout: ``id = 6 * layout_code + k``.
Rectangles are ``(x0, y0, x1, y1)`` in mm from the sheet's top-left corner.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache

import numpy as np

from pipeline.colorimetry.srgb import srgb_encode

PAPERS_MM: dict[str, tuple[float, float]] = {"a4": (210.0, 297.0), "letter": (215.9, 279.4)}
LAYOUTS: tuple[str, ...] = ("shapes", "pairs", "chart")
CELL_GRID: dict[str, tuple[int, int]] = {"shapes": (4, 4), "pairs": (4, 3), "chart": (1, 1)}
"""(columns, rows) of exemplar cells per layout."""

MARKERS_PER_SHEET = 6
N_LAYOUT_CODES = len(PAPERS_MM) * len(LAYOUTS)
MARKER_SIZE_MM = 15.0
MARKER_INSET_MM = 6.0
ARUCO_DICTIONARY = 0
"""``cv2.aruco.DICT_4X4_50`` (OpenCV is imported where it draws, not to list the layouts)."""

WHITE_REFLECTANCE = 0.90
GREY_REFLECTANCE = 0.18
NEUTRAL_RAMP = (0.06, 0.11, 0.18, 0.32, 0.50, 0.75)
"""Nominal reflectances of the neutral test ramp (never used to set white balance)."""
N_SWATCHES = 12
"""Test swatch slots ("your paints"), two rows of six."""

Rect = tuple[float, float, float, float]


@dataclass(frozen=True)
class SheetLayout:
    """Everything about a capture sheet that has a position, in mm."""

    paper: str
    layout: str
    width_mm: float
    height_mm: float
    markers: dict[int, Rect]
    white_patch: Rect
    grey_patch: Rect
    neutral_ramp: tuple[Rect, ...]
    colorchecker_patches: tuple[Rect, ...]
    swatches: tuple[Rect, ...]
    ruler: Rect
    cells: tuple[Rect, ...]
    paper_samples: tuple[Rect, ...] = field(repr=False)
    """Blank-paper areas between the printed elements, used for flat-fielding."""

    @property
    def layout_code(self) -> int:
        """The code carried by the marker ids."""
        return layout_code(self.paper, self.layout)

    @property
    def colorchecker_zone(self) -> Rect:
        """Bounding rectangle of the optional ColorChecker zone."""
        xs = [r[0] for r in self.colorchecker_patches] + [r[2] for r in self.colorchecker_patches]
        ys = [r[1] for r in self.colorchecker_patches] + [r[3] for r in self.colorchecker_patches]
        return (min(xs) - 1.0, min(ys) - 1.0, max(xs) + 1.0, max(ys) + 1.0)

    def marker_corners_mm(self) -> dict[int, np.ndarray]:
        """Each marker's four corners (TL, TR, BR, BL — ArUco's order) in mm."""
        return {
            mid: np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
            for mid, (x0, y0, x1, y1) in self.markers.items()
        }


def layout_code(paper: str, layout: str) -> int:
    """Index of a (paper, layout) pair; marker ids are ``6 * code + k``."""
    return list(PAPERS_MM).index(paper) * len(LAYOUTS) + LAYOUTS.index(layout)


def layout_from_marker_id(marker_id: int) -> tuple[str, str]:
    """The (paper, layout) a marker id belongs to.

    Raises
    ------
    ValueError
        If the id belongs to no sheet this project prints.
    """
    code = marker_id // MARKERS_PER_SHEET
    if code >= N_LAYOUT_CODES:
        raise ValueError(f"ArUco id {marker_id} is not on any capture sheet of this project")
    return list(PAPERS_MM)[code // len(LAYOUTS)], LAYOUTS[code % len(LAYOUTS)]


def _grid(x0: float, y0: float, size: float, pitch: float, cols: int, rows: int) -> list[Rect]:
    """Row-major square patches of ``size`` mm on a ``pitch`` mm grid."""
    return [
        (x0 + c * pitch, y0 + r * pitch, x0 + c * pitch + size, y0 + r * pitch + size)
        for r in range(rows)
        for c in range(cols)
    ]


@cache
def sheet_layout(paper: str = "a4", layout: str = "shapes") -> SheetLayout:
    """The geometry of one capture sheet.

    Parameters
    ----------
    paper
        ``"a4"`` or ``"letter"``.
    layout
        ``"shapes"`` (4×4 cells, single strokes and decorative patterns), ``"pairs"``
        (4×3 cells, smear/smudge pairs) or ``"chart"`` (one cell for a colour chart).
    """
    if paper not in PAPERS_MM:
        raise ValueError(f"unknown paper {paper!r}; choose one of {', '.join(PAPERS_MM)}")
    if layout not in LAYOUTS:
        raise ValueError(f"unknown layout {layout!r}; choose one of {', '.join(LAYOUTS)}")
    width, height = PAPERS_MM[paper]
    code = layout_code(paper, layout)
    s, m = MARKER_SIZE_MM, MARKER_INSET_MM
    xs = (m, (width - s) / 2, width - m - s)
    ys = (m, height - m - s)
    positions = [
        (xs[0], ys[0]),
        (xs[1], ys[0]),
        (xs[2], ys[0]),
        (xs[2], ys[1]),
        (xs[1], ys[1]),
        (xs[0], ys[1]),
    ]
    markers = {
        MARKERS_PER_SHEET * code + k: (x, y, x + s, y + s) for k, (x, y) in enumerate(positions)
    }
    left = m + s + 8.0
    white = (left, 8.0, left + 20.0, 28.0)
    grey = (left + 24.0, 8.0, left + 44.0, 28.0)
    ramp = tuple(_grid(left, 32.0, 13.0, 14.0, len(NEUTRAL_RAMP), 1))
    swatches = tuple(_grid(left, 48.0, 7.5, 8.0, N_SWATCHES // 2, 2))
    cc_x0 = width - m - s - 4.0 - 6 * 11.0
    colorchecker = tuple(_grid(cc_x0, 8.0, 10.0, 11.0, 6, 4))
    cells_top, cells_bottom = 68.0, height - m - s - 20.0
    cols, rows = CELL_GRID[layout]
    cell_w, cell_h = (width - 2 * m) / cols, (cells_bottom - cells_top) / rows
    cells = tuple(
        (m + c * cell_w, cells_top + r * cell_h, m + (c + 1) * cell_w, cells_top + (r + 1) * cell_h)
        for r in range(rows)
        for c in range(cols)
    )
    ruler = (width / 2 - 50.0, cells_bottom + 5.0, width / 2 + 50.0, cells_bottom + 11.0)
    paper_samples = (
        *[(m + 1, y, m + s - 1, y + 6) for y in np.linspace(26.0, 58.0, 4)],
        *[(width - m - s + 1, y, width - m - 1, y + 6) for y in np.linspace(56.0, 58.0, 1)],
        *[(x, 64.0, x + 8, 67.0) for x in np.linspace(left + 60.0, width - m - 8, 9)],
        *[
            (x, cells_bottom + 13.0, x + 8, cells_bottom + 17.0)
            for x in np.linspace(m, width - m - 8, 12)
        ],
        *[
            (x, height - m - s + 2, x + 8, height - m - 2)
            for x in (m + s + 4, width / 2 - s / 2 - 14, width / 2 + s / 2 + 6, width - m - s - 12)
        ],
        *[(x, 2.0, x + 8, 4.5) for x in np.linspace(m, width - m - 8, 10)],
    )
    return SheetLayout(
        paper=paper,
        layout=layout,
        width_mm=width,
        height_mm=height,
        markers=markers,
        white_patch=white,
        grey_patch=grey,
        neutral_ramp=ramp,
        colorchecker_patches=colorchecker,
        swatches=swatches,
        ruler=ruler,
        cells=cells,
        paper_samples=paper_samples,
    )


def mm_to_px(points_mm: np.ndarray, px_per_mm: float) -> np.ndarray:
    """Sheet mm → raster pixel coordinates (pixel centres at integer coordinates)."""
    return np.asarray(points_mm, dtype=np.float64) * px_per_mm - 0.5


def px_to_mm(points_px: np.ndarray, px_per_mm: float) -> np.ndarray:
    """Raster pixel coordinates → sheet mm (inverse of :func:`mm_to_px`)."""
    return (np.asarray(points_px, dtype=np.float64) + 0.5) / px_per_mm


def rect_to_px_slices(rect: Rect, px_per_mm: float, inset_mm: float = 0.0) -> tuple[slice, slice]:
    """Row and column slices of the pixels whose centres lie inside ``rect`` (shrunk by inset)."""
    x0, y0, x1, y1 = rect
    c0, c1 = (np.array([x0 + inset_mm, x1 - inset_mm]) * px_per_mm).round().astype(int)
    r0, r1 = (np.array([y0 + inset_mm, y1 - inset_mm]) * px_per_mm).round().astype(int)
    return slice(r0, r1), slice(c0, c1)


def mm_to_px_matrix(px_per_mm: float) -> np.ndarray:
    """3×3 homography taking sheet mm to raster pixel coordinates."""
    return np.array([[px_per_mm, 0, -0.5], [0, px_per_mm, -0.5], [0, 0, 1.0]])


@cache
def marker_bits(marker_id: int) -> np.ndarray:
    """The 6×6 module pattern (1 = white) of an ArUco marker, border included."""
    import cv2

    dictionary = cv2.aruco.getPredefinedDictionary(ARUCO_DICTIONARY)
    image = cv2.aruco.generateImageMarker(dictionary, marker_id, 6, borderBits=1)
    return (image > 127).astype(np.uint8)


def rect_coverage(
    rect: Rect, px_per_mm: float, shape: tuple[int, int]
) -> tuple[tuple[slice, slice], np.ndarray]:
    """Antialiased coverage (0–1) of an mm rectangle over the pixels it touches.

    Returns the raster slices of the touched window and the coverage within it.
    """
    import cv2

    shift = 4
    x0, y0, x1, y1 = (np.array(rect) * px_per_mm * (1 << shift)).round().astype(np.int64)
    pad = 2
    r0, c0 = max(int(y0 >> shift) - pad, 0), max(int(x0 >> shift) - pad, 0)
    r1 = min(int(y1 >> shift) + pad + 1, shape[0])
    c1 = min(int(x1 >> shift) + pad + 1, shape[1])
    window = (slice(r0, max(r1, r0)), slice(c0, max(c1, c0)))
    local = np.zeros((max(r1 - r0, 0), max(c1 - c0, 0)), np.uint8)
    if local.size:
        poly = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.int64)
        # Pixel centres sit at +0.5 px: shift the polygon back by half a pixel.
        poly = poly - np.array([c0 << shift, r0 << shift]) - (1 << (shift - 1))
        cv2.fillPoly(local, [poly.astype(np.int32)], 255, lineType=cv2.LINE_AA, shift=shift)
    return window, local.astype(np.float32) / 255.0


def _fill_rect(ink: np.ndarray, rect: Rect, px_per_mm: float, value: float) -> None:
    """Antialiased fill of an mm rectangle into a float coverage raster (max-combine)."""
    window, cover = rect_coverage(rect, px_per_mm, ink.shape)
    np.maximum(ink[window], cover * value, out=ink[window])


def _outline_rect(ink: np.ndarray, rect: Rect, px_per_mm: float, line_mm: float) -> None:
    """Thin outline of an mm rectangle."""
    x0, y0, x1, y1 = rect
    for r in (
        (x0, y0, x1, y0 + line_mm),
        (x0, y1 - line_mm, x1, y1),
        (x0, y0, x0 + line_mm, y1),
        (x1 - line_mm, y0, x1, y1),
    ):
        _fill_rect(ink, r, px_per_mm, 1.0)


def _text(
    ink: np.ndarray, text: str, at_mm: tuple[float, float], px_per_mm: float, height_mm: float = 2.5
) -> None:
    """Small black label with its baseline-left at ``at_mm``."""
    import cv2

    scale = height_mm * px_per_mm / 22.0
    thickness = max(1, round(scale * 1.6))
    (w, h), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, thickness)
    x, y = round(at_mm[0] * px_per_mm), round(at_mm[1] * px_per_mm)
    pad = thickness + 2
    r0, c0 = max(y - h - pad, 0), max(x - pad, 0)
    r1, c1 = min(y + base + pad, ink.shape[0]), min(x + w + pad, ink.shape[1])
    layer = np.zeros((r1 - r0, c1 - c0), np.uint8)
    cv2.putText(
        layer, text, (x - c0, y - r0), cv2.FONT_HERSHEY_SIMPLEX, scale, 255, thickness, cv2.LINE_AA
    )
    np.maximum(ink[r0:r1, c0:c1], layer.astype(np.float32) / 255.0, out=ink[r0:r1, c0:c1])


def render_ink(sheet: SheetLayout, px_per_mm: float, with_labels: bool = True) -> np.ndarray:
    """Black-ink coverage (0–1) of everything printed on the sheet, at ``px_per_mm``.

    Markers, ruler ticks, cell outlines and numbers, zone outlines and labels. The grey
    patch and neutral ramp are tone fills and not part of the ink (see :func:`render_print`).
    """
    h = round(sheet.height_mm * px_per_mm)
    w = round(sheet.width_mm * px_per_mm)
    ink = np.zeros((h, w), np.float32)
    for mid, (x0, y0, x1, _) in sheet.markers.items():
        bits = marker_bits(mid)
        module = (x1 - x0) / bits.shape[0]
        for r, c in zip(*np.nonzero(bits == 0), strict=True):
            _fill_rect(
                ink,
                (x0 + c * module, y0 + r * module, x0 + (c + 1) * module, y0 + (r + 1) * module),
                px_per_mm,
                1.0,
            )
    line = 0.3
    rx0, ry0, rx1, ry1 = sheet.ruler
    _fill_rect(ink, (rx0, ry1 - line, rx1, ry1), px_per_mm, 1.0)
    for k in range(101):
        tick = 6.0 if k % 10 == 0 else (4.0 if k % 5 == 0 else 2.5)
        x = rx0 + k
        _fill_rect(ink, (x - line / 2, ry1 - tick, x + line / 2, ry1), px_per_mm, 1.0)
    for k, cell in enumerate(sheet.cells):
        _outline_rect(ink, cell, px_per_mm, 0.2)
        if with_labels:
            _text(ink, f"{k + 1:02d}", (cell[2] - 6.0, cell[3] - 1.5), px_per_mm, 2.0)
    _outline_rect(ink, sheet.white_patch, px_per_mm, 0.3)
    _outline_rect(ink, sheet.colorchecker_zone, px_per_mm, 0.3)
    for r in sheet.swatches:
        _outline_rect(ink, r, px_per_mm, 0.2)
    if with_labels:
        _text(ink, "white", (sheet.white_patch[0], sheet.white_patch[3] + 2.6), px_per_mm, 1.8)
        _text(ink, "grey 18%", (sheet.grey_patch[0], sheet.grey_patch[3] + 2.6), px_per_mm, 1.8)
        _text(
            ink,
            "your paints (optional)",
            (sheet.swatches[0][0], sheet.swatches[-1][3] + 2.6),
            px_per_mm,
            1.8,
        )
        zone = sheet.colorchecker_zone
        _text(ink, "ColorChecker (optional)", (zone[0], zone[3] + 2.8), px_per_mm, 1.8)
        _text(ink, f"layout {sheet.paper}/{sheet.layout}  100 mm", (rx0, ry0 - 0.5), px_per_mm, 1.8)
    return ink


def render_print(sheet: SheetLayout, px_per_mm: float) -> np.ndarray:
    """The printable sheet as an 8-bit grey image (sRGB-encoded tones)."""
    reflectance = np.ones(
        (round(sheet.height_mm * px_per_mm), round(sheet.width_mm * px_per_mm)), np.float32
    )
    for rect, value in (
        (sheet.grey_patch, GREY_REFLECTANCE),
        *zip(sheet.neutral_ramp, NEUTRAL_RAMP, strict=True),
    ):
        window, cover = rect_coverage(rect, px_per_mm, reflectance.shape)
        reflectance[window] += cover * (value - reflectance[window])
    reflectance *= 1 - render_ink(sheet, px_per_mm)
    return np.round(srgb_encode(reflectance) * 255).astype(np.uint8)
