"""Cell colours of a photographed compositing chart (dissertation §5.4, docs/architecture.md §8).

A chart is located as a homography from the *chart unit square* (cells ``cols × rows``) to
decoded image px: from the sheet's geometry (fiducials), from the painted area's outline
(a chart photographed without the sheet) or from OpenCV's ColorChecker detector. Each
cell is sampled on a regular grid over its centre (:data:`CENTRE_FRACTION` of a side, away
from pooled edges); the decoder has already undone the transfer curve (linear Rec.709,
calibrated), so the colour is a trimmed mean in linear light, converted to D65 CIELAB.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pipeline.capture.chart_grid import chart_cells_mm, chart_pitch_mm, unit_cell_points
from pipeline.capture.sheet import mm_to_px
from pipeline.colorimetry.spectra import XYZ_to_Lab_d65
from pipeline.decode.calibration import REC709_TO_XYZ
from pipeline.decode.colorchecker import find_colorchecker
from pipeline.geometry import apply_homography

CLIP_Y = 1.0
"""Luminance above a perfect white diffuser: glare or a saturated sensor, not paint."""
CLIPPED_FLAG = 0.02
"""A cell with more than this share of clipped samples is flagged ``clipped``."""
USABLE_MIN = 0.2
"""Below this share of unclipped samples a cell cannot be measured at all."""
GUTTER_TOPHAT = 0.08
"""A gutter is this much brighter (relative, in some channel) than the cells beside it."""
NON_UNIFORM_DE = 4.0
"""A cell whose samples lie a median ΔE76 above this from its mean is ``non_uniform``."""
UNMEASURED = (np.full(3, np.nan), np.full(3, np.nan), np.nan)
"""Lab, rgb and spread of a cell that could not be measured."""
UNIT = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])


@dataclass(frozen=True)
class ChartGrid:
    """A chart's cells: ``rows × cols`` of the unit square, mapped into the image."""

    rows: int
    cols: int
    unit_to_image: np.ndarray
    source: str


@dataclass(frozen=True)
class CellColour:
    """One cell's measured colour (CIELAB; ``rgb``: the trimmed mean in decoded linear
    Rec.709) and how trustworthy it is."""

    row: int
    col: int
    Lab: np.ndarray
    rgb: np.ndarray
    spread_de76: float
    clipped_fraction: float
    flags: tuple[str, ...]


def _quad_homography(quad_px: np.ndarray) -> np.ndarray:
    return cv2.getPerspectiveTransform(UNIT.astype(np.float32), quad_px.astype(np.float32))


def sheet_grid(area_mm: tuple[float, float, float, float], n: int, px_per_mm: float) -> ChartGrid:
    """The grid of an N-paint chart painted in the chart sheet's cell (rectified image)."""
    cells = chart_cells_mm(area_mm, n)
    half = (chart_pitch_mm(area_mm, n) - (cells[0][2][2] - cells[0][2][0])) / 2
    x0, y0 = cells[0][2][0] - half, cells[0][2][1] - half
    x1, y1 = cells[-1][2][2] + half, cells[-1][2][3] + half
    quad = mm_to_px(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]), px_per_mm)
    return ChartGrid(n + 1, n + 1, _quad_homography(quad), "sheet")


def colorchecker_grid(rgb_linear: np.ndarray) -> ChartGrid | None:
    """The 6 × 4 patches of a ColorChecker 24 found by OpenCV's ``mcc`` detector, or None."""
    box = find_colorchecker(rgb_linear)
    if box is None:
        return None
    return ChartGrid(4, 6, _quad_homography(box), "colorchecker")


def _cell_blobs(rgb_linear: np.ndarray) -> list[np.ndarray]:
    """Contours of the chart's cells: squares of one size between brighter gutters.

    A white top-hat finds the gutters (paper lines a few mm wide, brighter in some channel
    than the cells beside them, whatever the vignetting); what lies between them are the
    candidate cells.
    """
    rgb = np.asarray(rgb_linear, np.float32)
    side = max(3, round(min(rgb.shape[:2]) / 150))
    smooth = cv2.GaussianBlur(rgb, (0, 0), side / 4)
    opened = cv2.morphologyEx(smooth, cv2.MORPH_OPEN, np.ones((3 * side, 3 * side), np.uint8))
    tophat = ((smooth - opened) / np.maximum(opened, 1e-4)).max(axis=2)
    between = (tophat <= GUTTER_TOPHAT).astype(np.uint8)
    between = cv2.morphologyEx(between, cv2.MORPH_OPEN, np.ones((side, side), np.uint8))
    contours, _ = cv2.findContours(between, cv2.RETR_LIST, cv2.CHAIN_APPROX_SIMPLE)
    squares = []
    for contour in contours:
        area = cv2.contourArea(contour)
        (_, _), (w, h), _ = cv2.minAreaRect(contour)
        if area > 16 * side * side and area > 0.8 * w * h and max(w, h) < 1.3 * min(w, h):
            squares.append((area, contour))
    if len(squares) < 8:
        return []
    # The chart's cells are the most numerous squares of one size (the ColorChecker's
    # patches, cards and swatches come in smaller groups or other sizes).
    log_area = np.log([a for a, _ in squares])
    counts = [(np.abs(log_area - v) < 0.3).sum() for v in log_area]
    typical = log_area[int(np.argmax(counts))]
    cells = [(a, c) for (a, c), v in zip(squares, log_area, strict=True) if abs(v - typical) < 0.3]
    centres = np.array([c.reshape(-1, 2).mean(axis=0) for _, c in cells])
    gaps = np.linalg.norm(centres[:, None] - centres[None], axis=2)
    np.fill_diagonal(gaps, np.inf)
    nearest = gaps.min(axis=1)
    keep = nearest <= 1.5 * np.median(nearest)  # a lone square of the same size is not a cell
    return [c for (_, c), k in zip(cells, keep, strict=True) if k]


def _grid_indices(centres: np.ndarray) -> dict[int, tuple[int, int]]:
    """Grid (row, col) of cell centres, by walking from neighbour to neighbour.

    Steps between neighbours follow the grid's two axes; each step is classified against
    the axes as seen locally (the previous step's own vectors), so perspective is fine.
    """
    gaps = np.linalg.norm(centres[:, None] - centres[None], axis=2)
    np.fill_diagonal(gaps, np.inf)
    pitch = float(np.median(gaps.min(axis=1)))
    start = int(np.argmin(np.linalg.norm(centres - np.median(centres, axis=0), axis=1)))
    axes = {start: (np.array([pitch, 0.0]), np.array([0.0, pitch]))}  # local col, row steps
    index = {start: (0, 0)}
    queue = [start]
    while queue:
        k = queue.pop(0)
        col_step, row_step = axes[k]
        for m in np.nonzero(gaps[k] < 1.45 * pitch)[0]:
            if m in index:
                continue
            step = centres[m] - centres[k]
            options = [
                (col_step, (0, 1)),
                (-col_step, (0, -1)),
                (row_step, (1, 0)),
                (-row_step, (-1, 0)),
            ]
            vector, (dr, dc) = min(options, key=lambda o: np.linalg.norm(step - o[0]))
            if np.linalg.norm(step - vector) > 0.35 * pitch:
                continue  # a diagonal neighbour: reached through a side neighbour instead
            r, c = index[k]
            index[int(m)] = (r + dr, c + dc)
            sign = 1 if dr + dc > 0 else -1
            axes[int(m)] = (sign * step, row_step) if dc else (col_step, sign * step)
            queue.append(int(m))
    return index


def painted_area_grid(rgb_linear: np.ndarray, n: int) -> ChartGrid | None:
    """A painted chart photographed without the sheet: its grid, from the cells themselves.

    Cells are squares off the paper's colour. Their centres are put on the grid by walking
    between neighbours; the bare corner cell (0, 0) tells which corner is the top-left;
    a RANSAC homography from the grid to the centres maps the chart (perspective included).
    """
    cells = _cell_blobs(rgb_linear)
    if len(cells) < 8:
        return None
    centres = np.array([c.reshape(-1, 2).mean(axis=0) for c in cells])
    index = _grid_indices(centres)
    ids = np.array(list(index.values()))
    ids -= ids.min(axis=0)
    side = int(ids.max()) + 1
    # The bare cell is the corner with no cell: turn the grid until it is (0, 0).
    present = {tuple(v) for v in ids}
    for _ in range(4):
        if (0, 0) not in present:
            break
        ids = np.stack([ids[:, 1], side - 1 - ids[:, 0]], axis=1)  # a quarter turn
        present = {tuple(v) for v in ids}
    unit = (ids[:, ::-1] + 0.5) / side  # (x = col, y = row) in the unit square
    H, inliers = cv2.findHomography(
        unit.astype(np.float32),
        centres[list(index)].astype(np.float32),
        cv2.RANSAC,
        0.15 * float(np.median(np.ptp(centres, axis=0))) / side,
    )
    if H is None or inliers.sum() < 8:
        return None
    return ChartGrid(n + 1, n + 1, H, "detected")


def sample_cell(rgb_linear: np.ndarray, grid: ChartGrid, row: int, col: int) -> np.ndarray:
    """Linear RGB samples ``(m, 3)`` over the centre of one cell (bilinear)."""
    points = unit_cell_points(grid.rows, grid.cols, row, col)
    return _remap(rgb_linear, apply_homography(grid.unit_to_image, points))


def Lab_of_linear(rgb: np.ndarray) -> np.ndarray:
    """D65 CIELAB of linear Rec.709 (Y = 1 for a perfect white)."""
    return np.asarray(XYZ_to_Lab_d65(rgb @ REC709_TO_XYZ.T))


def measure_cell(samples: np.ndarray, row: int, col: int) -> CellColour:
    """Trimmed-mean colour (10–90 % per channel) of a cell's unclipped samples, with flags."""
    finite = np.all(np.isfinite(samples), axis=1)
    samples = samples[finite]
    if len(samples) == 0:
        return CellColour(row, col, *UNMEASURED, 1.0, ("outside",))
    clipped = (samples @ REC709_TO_XYZ[1] >= CLIP_Y) | (samples.max(axis=1) >= CLIP_Y)
    clipped_fraction = float(clipped.mean())
    usable = samples[~clipped]
    if len(usable) < USABLE_MIN * len(samples):
        return CellColour(row, col, *UNMEASURED, clipped_fraction, ("clipped",))
    lo, hi = np.percentile(usable, [10, 90], axis=0)
    inside = (usable >= lo) & (usable <= hi)
    mean = np.sum(np.where(inside, usable, 0.0), axis=0) / np.maximum(inside.sum(axis=0), 1)
    Lab = Lab_of_linear(mean)
    spread = float(np.median(np.linalg.norm(Lab_of_linear(usable) - Lab, axis=1)))
    flags = []
    if clipped_fraction > CLIPPED_FLAG:
        flags.append("clipped")
    if spread > NON_UNIFORM_DE:
        flags.append("non_uniform")
    return CellColour(row, col, Lab, mean, spread, clipped_fraction, tuple(flags))


def measure_grid(rgb_linear: np.ndarray, grid: ChartGrid) -> list[CellColour]:
    """Every cell of a grid, row-major."""
    rgb_linear = np.asarray(rgb_linear, np.float32)
    return [
        measure_cell(sample_cell(rgb_linear, grid, r, c), r, c)
        for r in range(grid.rows)
        for c in range(grid.cols)
    ]


def gutter_contrast(Y: np.ndarray, unit_to_image: np.ndarray, k: int) -> float:
    """Mean luminance on the would-be gutters of a ``k × k`` grid minus that on its cell centres.

    Lines across the chart square along both axes; gutters are bare paper, so the right
    grid (and its divisors) gives the largest contrast.
    """
    t = np.linspace(0.02, 0.98, 300)

    def mean_on(lines: np.ndarray) -> float:
        values = []
        for line in lines:
            for pts in (
                np.stack([np.full_like(t, line), t], 1),
                np.stack([t, np.full_like(t, line)], 1),
            ):
                values.append(_remap(Y, apply_homography(unit_to_image, pts)))
        return float(np.nanmean(np.concatenate(values)))

    return mean_on(np.arange(1, k) / k) - mean_on((np.arange(k) + 0.5) / k)


def detect_cells_per_side(rgb_linear: np.ndarray, unit_to_image: np.ndarray, most: int = 17) -> int:
    """The number of cells per side of a painted grid (gutters of bare paper between cells).

    The largest k whose gutter contrast is within 80 % of the best: a divisor of the true
    k puts its gutters and centres on true ones too, a multiple does not.
    """
    Y = (rgb_linear @ REC709_TO_XYZ[1].astype(np.float32)).astype(np.float32)
    contrast = {k: gutter_contrast(Y, unit_to_image, k) for k in range(2, most + 1)}
    best = max(contrast.values())
    return max(k for k, c in contrast.items() if c >= 0.8 * best)


def _remap(image: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Bilinear samples of an image at points ``(m, 2)`` (NaN outside)."""
    maps = points.astype(np.float32).reshape(-1, 1, 2)
    out = cv2.remap(
        np.asarray(image, np.float32),  # no copy when it already is float32
        maps,
        None,
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=(np.nan,) * 4,
    )
    return (
        out.reshape(len(points), -1).squeeze(-1)
        if image.ndim == 2
        else out.reshape(len(points), -1)
    )
