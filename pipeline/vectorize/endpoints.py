"""Automatic end points for a stroke, so the pipeline runs unattended (docs/architecture.md §5).

The farthest pair of the region (geodesically) finds the two ends of even a strongly bent
stroke, but on a blunt brush end it lands in a corner. So the ends are refined as in the
prototype that worked on all 20 real strokes: the centroids of the region's end slabs (the
0.5–2 % and 98–99.5 % quantiles) along its principal axis, snapped into the region. A bent
stroke (geodesic length well above its extent along that axis) uses the principal axis of
the region near each geodesic end instead. The start is the end with more paint (a brush
lands loaded and lifts off dry); annotations always override the proposal.
"""

from __future__ import annotations

import cv2
import numpy as np
from skimage.graph import MCP_Geometric

from pipeline.geometry import arc_length, resample_polyline
from pipeline.vectorize.spine import smooth_polyline

STRAIGHT_RATIO = 1.3
"""A region whose geodesic length is within this factor of its extent along its principal
axis is treated as straight."""


def _geodesic(region: np.ndarray, seed_rc: tuple[int, int]) -> np.ndarray:
    costs = np.where(region, 1.0, np.inf)
    distance, _ = MCP_Geometric(costs).find_costs([seed_rc])
    return np.where(region, distance, np.inf)


def _farthest(distance: np.ndarray) -> tuple[int, int]:
    finite = np.where(np.isfinite(distance), distance, -1.0)
    return np.unravel_index(int(np.argmax(finite)), distance.shape)


def _slab_centroids(
    pts: np.ndarray, axis: np.ndarray, slab: tuple[float, float]
) -> tuple[np.ndarray, np.ndarray]:
    """Centroids of the two end slabs of ``pts`` along ``axis`` (low end first)."""
    t = (pts - pts.mean(axis=0)) @ axis
    q = np.quantile(t, [1 - slab[1], 1 - slab[0], slab[0], slab[1]])
    low = pts[(t >= q[0]) & (t <= q[1])].mean(axis=0)
    high = pts[(t >= q[2]) & (t <= q[3])].mean(axis=0)
    return low, high


def _principal_axis(pts: np.ndarray) -> np.ndarray:
    _, _, vt = np.linalg.svd(pts - pts.mean(axis=0), full_matrices=False)
    return vt[0]


def _snap(region: np.ndarray, point: np.ndarray) -> np.ndarray:
    ry, rx = np.nonzero(region)
    k = int(np.argmin((rx - point[0]) ** 2 + (ry - point[1]) ** 2))
    return np.array([rx[k], ry[k]], np.float64)


def _local_end(
    region: np.ndarray, distance_from_end: np.ndarray, reach: float, slab: tuple[float, float]
) -> np.ndarray:
    """End slab centroid along the principal axis of the region near one end (bent strokes)."""
    ys, xs = np.nonzero(region & (distance_from_end <= reach))
    pts = np.stack([xs, ys], axis=1).astype(np.float64)
    axis = _principal_axis(pts)
    end_rc = np.unravel_index(int(np.argmin(distance_from_end)), region.shape)
    if np.dot(np.array([end_rc[1], end_rc[0]]) - pts.mean(axis=0), axis) < 0:
        axis = -axis
    return _slab_centroids(pts, axis, slab)[1]


def propose_endpoints(
    region: np.ndarray, alpha: np.ndarray | None = None, slab: tuple[float, float] = (0.98, 0.995)
) -> tuple[np.ndarray, np.ndarray]:
    """Start and end points ``(x, y)`` of the stroke in ``region`` (exemplar px).

    Parameters
    ----------
    region
        ``(H, W)`` bool stroke region (one piece).
    alpha
        Coverage, to tell the loaded start from the dry end; without it the first end
        found is the start.
    slab
        Quantile band of the end slab along the local axis.

    Raises
    ------
    ValueError
        Empty region.
    """
    if not region.any():
        raise ValueError("empty mask: nothing to propose end points for")
    ys, xs = np.nonzero(region)
    seed = (int(ys[len(ys) // 2]), int(xs[len(xs) // 2]))
    a = _farthest(_geodesic(region, seed))
    from_a = _geodesic(region, a)
    b = _farthest(from_a)
    from_b = _geodesic(region, b)
    length = float(from_a[b])
    pts = np.stack([xs, ys], axis=1).astype(np.float64)
    axis = _principal_axis(pts)
    t = (pts - pts.mean(axis=0)) @ axis
    if length <= STRAIGHT_RATIO * (t.max() - t.min()):
        # Nearly straight: the global principal axis's end slabs (docs/architecture.md §5).
        low, high = _slab_centroids(pts, axis, slab)
        a_xy = np.array([a[1], a[0]], np.float64)
        if np.linalg.norm(high - a_xy) < np.linalg.norm(low - a_xy):
            low, high = high, low
        ends = [low, high]
    else:
        # Bent: the slab along the local axis at each geodesic end.
        dt = cv2.distanceTransform(region.astype(np.uint8), cv2.DIST_L2, 5)
        reach = float(np.clip(2.5 * dt.max(), 4.0, 0.45 * max(length, 1.0)))
        ends = [_local_end(region, d, reach, slab) for d in (from_a, from_b)]
    ends = [_snap(region, e) for e in ends]
    reach = 0.2 * max(length, 1.0)
    if alpha is not None:
        paint = []
        for d in (from_a, from_b):
            near = region & (d <= reach)
            paint.append(float(alpha[near].mean()) if near.any() else 0.0)
        if paint[1] > paint[0]:
            ends.reverse()
    return ends[0], ends[1]


CURL_START_HALF_WIDTHS = 3.0
"""A curl is cut off an end only where it starts within this many half-widths of it."""


def curl_free_span(
    path: np.ndarray, half_width: float, radius: float
) -> tuple[int, int, np.ndarray]:
    """The part of a spine path between an end curl at either end (§4.4.2: the spine is
    the pattern's main line; a spiral or curl at its end is an ornament hanging off it).

    The path is resampled every px and smoothed over ``half_width``; from each end, a run
    of samples bending tighter than ``radius × half_width`` (radius of curvature) that
    starts within :data:`CURL_START_HALF_WIDTHS` half-widths of the end is a curl. A bend
    further in, or the wiggle of a stem between its leaves, is not. At most 40 % of the
    path goes at each end.

    Parameters
    ----------
    path
        ``(n, 2)`` points from start to end (the Dijkstra path between proposed ends).
    half_width
        The stroke's typical half-width (px) along the path.
    radius
        Tightest radius of curvature of the main line, in half-widths (0: no curl is cut).

    Returns
    -------
    ``(first, last, dense)``: ``dense`` the path resampled every px, ``first`` and
    ``last`` the indices of the main line's ends in it.

    A line whose end at (199, 0) winds into a spiral (its centre 30 px below, its inner
    end at y = 32) keeps the line and loses the spiral; the cut lies a little way into the
    spiral's first turn, whose radius of 30 px is close to 8 half-widths of 4 px:

    >>> line = np.stack([np.arange(200.0), np.zeros(200)], axis=1)
    >>> t = np.linspace(0.0, 3 * np.pi, 300)
    >>> r = 30.0 - 3.0 * t
    >>> spiral = np.stack([199 + r * np.sin(t), 30.0 - r * np.cos(t)], axis=1)
    >>> first, last, dense = curl_free_span(np.vstack([line, spiral[1:]]), 4.0, 8.0)
    >>> junction = np.array([199.0, 0.0])
    >>> first, bool(np.hypot(*(dense[last] - junction)) < 15.0), round(float(dense[-1, 1]))
    (0, True, 32)
    """
    n = max(int(np.ceil(arc_length(path)[-1])) + 1, 3)
    dense = resample_polyline(np.asarray(path, np.float64), n)
    smooth = smooth_polyline(dense, max(half_width, 2.0))
    d = np.gradient(smooth, axis=0)
    turning = np.abs(np.gradient(np.unwrap(np.arctan2(d[:, 1], d[:, 0]))))
    tight = radius * max(half_width, 1.0) * turning > 1.0
    zone = int(0.4 * n)
    start_within = int(CURL_START_HALF_WIDTHS * half_width) + 1

    def curl_length(bends: np.ndarray) -> int:
        begin = np.nonzero(bends[:start_within])[0]
        if not len(begin):
            return 0
        ends = np.nonzero(~bends[begin[0] : zone])[0]
        return int(begin[0] + (ends[0] if len(ends) else zone - begin[0]))

    return curl_length(tight), n - 1 - curl_length(tight[::-1]), dense
