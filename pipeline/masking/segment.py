"""Split a capture into exemplars: printed marks removed, one region per cell or per stroke.

docs/architecture.md §3 and §5 (what segmenting a real sheet needed): printed grid lines are
found as long thin dark lines (a black-hat filter, then openings with long line kernels),
and the darkening under them is inpainted from a thin band around them, so a stroke that
crosses a line stays whole; specks, digits, labels and scale bars are dropped because they
are small or thin (a stroke is at least ``min_half_width_mm`` thick somewhere).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage


def _line_kernel(length: int, horizontal: bool) -> np.ndarray:
    return np.ones((1, length) if horizontal else (length, 1), np.uint8)


def printed_lines(
    D: np.ndarray, px_per_mm: float, min_length_mm: float = 15.0, max_width_mm: float = 0.8
) -> tuple[np.ndarray, np.ndarray]:
    """Masks of long thin horizontal and vertical printed lines (a grid) in a darkening image.

    Returns
    -------
    horizontal, vertical
        ``(H, W)`` bool masks.
    """
    size = 2 * max(1, round(max_width_mm * px_per_mm)) + 1
    thin = cv2.morphologyEx(
        D, cv2.MORPH_TOPHAT, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))
    )
    thin = (thin > 0.06).astype(np.uint8)
    length = max(3, round(min_length_mm * px_per_mm))
    return tuple(
        cv2.morphologyEx(thin, cv2.MORPH_OPEN, _line_kernel(length, horizontal)) > 0
        for horizontal in (True, False)
    )


def inpaint_printed(D: np.ndarray, printed: np.ndarray, band_px: int = 2) -> np.ndarray:
    """Darkening with the ``printed`` pixels (grown by ``band_px``) filled in from around them."""
    if not printed.any():
        return D
    grown = cv2.dilate(printed.astype(np.uint8), np.ones((2 * band_px + 1,) * 2, np.uint8))
    # 16-bit input: OpenCV 5's float inpainting returns values far outside the data range.
    D16 = np.round(np.clip(D, 0, 1) * 65535).astype(np.uint16)
    filled = cv2.inpaint(D16, grown, 2 * band_px + 1, cv2.INPAINT_TELEA)
    return np.where(grown > 0, filled / np.float32(65535), D).astype(np.float32)


def line_positions(mask: np.ndarray, axis: int, min_fraction: float = 0.5) -> np.ndarray:
    """Centres of the lines in a horizontal (``axis=1``) or vertical (``axis=0``) line mask.

    A line is a run of rows (columns) whose line pixels cover ≥ ``min_fraction`` of the
    longest one's.
    """
    profile = mask.sum(axis=axis).astype(np.float64)
    if profile.max() <= 0:
        return np.zeros(0)
    on = profile >= min_fraction * profile.max()
    labels, n = ndimage.label(on)
    index = np.arange(len(profile))
    return np.array(
        [np.average(index[labels == k], weights=profile[labels == k]) for k in range(1, n + 1)]
    )


@dataclass(frozen=True)
class Region:
    """One exemplar's region in the capture: its pixels and where it sits."""

    labels_index: int
    bbox: tuple[int, int, int, int]
    """``(x0, y0, x1, y1)`` in capture px, end-exclusive."""
    centroid: tuple[float, float]
    area_px: int


def stroke_regions(
    mask: np.ndarray, px_per_mm: float, min_area_mm2: float, min_half_width_mm: float
) -> tuple[np.ndarray, list[Region]]:
    """Connected stroke regions of a binary mask, without specks and thin marks.

    A region survives when its area is ≥ ``min_area_mm2`` and its distance transform
    reaches ``min_half_width_mm`` somewhere (digits, handwriting, scale bars and grid
    remnants are thinner than any brush stroke).

    Returns
    -------
    labels
        ``(H, W)`` int32, 0 = background, ``k`` = the ``k``-th kept region.
    regions
        The kept regions in label order.
    """
    labels, n = ndimage.label(mask)
    if n == 0:
        return np.zeros(mask.shape, np.int32), []
    index = np.arange(1, n + 1)
    # Counts and sums per label over the labelled pixels only, with bincount (scipy's
    # labelled maximum sorts the whole image: 0.6 s of a 6 MP sheet's 3 s).
    ys, xs = np.nonzero(labels)
    at = labels[ys, xs]
    areas = np.bincount(at, minlength=n + 1)[1:]
    distance = cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, 5)
    wide = distance[ys, xs] >= min_half_width_mm * px_per_mm
    keep = (areas >= min_area_mm2 * px_per_mm**2) & (np.bincount(at[wide], minlength=n + 1)[1:] > 0)
    relabel = np.zeros(n + 1, np.int32)
    relabel[index[keep]] = np.arange(1, int(keep.sum()) + 1)
    kept = relabel[labels]
    slices = ndimage.find_objects(kept)
    kept_at = relabel[at]
    count = np.bincount(kept_at, minlength=len(slices) + 1)[1:]
    centroids = [
        (y / c, x / c)
        for y, x, c in zip(
            np.bincount(kept_at, ys.astype(np.float64), len(slices) + 1)[1:],
            np.bincount(kept_at, xs.astype(np.float64), len(slices) + 1)[1:],
            count,
            strict=True,
        )
    ]
    regions = [
        Region(
            k + 1,
            (sl[1].start, sl[0].start, sl[1].stop, sl[0].stop),
            (float(c[1]), float(c[0])),
            int(areas[keep][k]),
        )
        for k, (sl, c) in enumerate(zip(slices, centroids, strict=True))
    ]
    return kept, regions


def reading_order(
    centroids: np.ndarray, row_lines: np.ndarray, col_lines: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Order regions as a person reads the sheet: by grid cell (row, then column).

    With a printed grid (its line positions), a region belongs to the cell holding its
    centroid; regions whose centroid lies outside the grid (scale bars, labels) get the cell
    ``(-1, -1)`` and are left out of ``order``. Without one, rows are formed by splitting
    the sorted centroid heights at gaps wider than a third of the median spacing.

    Returns
    -------
    order
        Indices into ``centroids`` in reading order.
    cells
        ``(n, 2)`` (row, column) of each region, ``-1`` when there is no grid.
    """
    n = len(centroids)
    if n == 0:
        return np.zeros(0, int), np.zeros((0, 2), int)
    if len(row_lines) >= 2 and len(col_lines) >= 2:
        rows = np.searchsorted(row_lines, centroids[:, 1]) - 1
        cols = np.searchsorted(col_lines, centroids[:, 0]) - 1
        inside = (
            (rows >= 0) & (rows < len(row_lines) - 1) & (cols >= 0) & (cols < len(col_lines) - 1)
        )
        cells = np.where(inside[:, None], np.stack([rows, cols], axis=1), -1)
        order = np.lexsort((centroids[:, 0], cols, rows))
        return order[inside[order]], cells
    by_y = np.argsort(centroids[:, 1], kind="stable")
    gaps = np.diff(centroids[by_y, 1])
    spacing = np.median(np.abs(np.diff(np.sort(centroids[:, 0])))) if n > 1 else 0.0
    threshold = max(np.median(gaps) if len(gaps) else 0.0, spacing) / 3.0
    row_of = np.zeros(n, int)
    row_of[by_y] = np.concatenate([[0], np.cumsum(gaps > threshold)])
    order = np.lexsort((centroids[:, 0], row_of))
    return order, np.full((n, 2), -1)


def bridge_pieces(mask: np.ndarray, width_px: int) -> np.ndarray:
    """``mask`` made one connected region: each further piece, largest first, is joined
    to what is joined already by a band ``width_px`` wide along the shortest segment
    between them (the pieces of one dry stroke, whose bristle marks fell apart).

    >>> m = np.zeros((9, 20), bool); m[2:7, 1:6] = True; m[2:7, 12:18] = True
    >>> bridged = bridge_pieces(m, 3)
    >>> ndimage.label(bridged)[1], bool(bridged[4, 9])
    (1, True)
    """
    labels, n = ndimage.label(mask)
    if n <= 1:
        return mask
    sizes = np.bincount(labels.ravel())[1:]
    order = np.argsort(-sizes, kind="stable") + 1
    joined = labels == order[0]
    out = mask.astype(np.uint8)
    for k in order[1:]:
        _, (iy, ix) = ndimage.distance_transform_edt(~joined, return_indices=True)
        ys, xs = np.nonzero(labels == k)
        distance = np.hypot(iy[ys, xs] - ys, ix[ys, xs] - xs)
        j = int(np.argmin(distance))
        target = (int(ix[ys[j], xs[j]]), int(iy[ys[j], xs[j]]))
        cv2.line(out, (int(xs[j]), int(ys[j])), target, 1, thickness=max(1, width_px))
        pieces = ndimage.label(out > 0)[0]
        joined = pieces == pieces[target[1], target[0]]
    return out > 0
