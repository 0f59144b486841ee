"""The query stroke: samples, rough outline and (s, v) parameterisation (dissertation §3.6).

From a path and a thickness per point (pressure × width) the query is resampled at the
library's sample spacing; the rough outline sweeps a rib of that thickness across the path
at each sample (§3.6: "we sweep line segments of the estimated length along and
perpendicular to the stroke path"), left = ``(t_y, −t_x)`` as in the library. Every canvas
pixel near the path gets ``s`` (fractional sample index along the path) and ``v``
(−1 right rib end … 0 spine … +1 left rib end).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from pipeline.geometry import arc_length, resample_polyline
from pipeline.library.features import matching_features

REACH = 1.15
"""Pixels up to this many half-thicknesses from the spine belong to the query region."""


@dataclass(frozen=True)
class Query:
    """A resampled query: samples ``x`` and rib ends ``l``, ``r`` (canvas px), features."""

    x: np.ndarray
    l: np.ndarray  # noqa: E741 - the dissertation's name
    r: np.ndarray
    thickness: np.ndarray
    features: np.ndarray

    def __len__(self) -> int:
        return len(self.x)


def check_path(points: np.ndarray, pressure: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """The path as ``(m, 2)`` float and pressure ``(m,)``, or a clear ValueError."""
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 2 or len(points) == 0:
        raise ValueError(f"a path is a list of (x, y) points; got an array of shape {points.shape}")
    if not np.all(np.isfinite(points)):
        raise ValueError("the path has NaN or infinite coordinates")
    if len(points) < 2 or arc_length(points)[-1] < 1.0:
        raise ValueError("the path needs at least two distinct points (a stroke has a length)")
    if pressure is None:
        pressure = np.ones(len(points))
    pressure = np.asarray(pressure, dtype=np.float64)
    if pressure.shape != (len(points),) or not np.all(np.isfinite(pressure)):
        raise ValueError(f"pressure needs one finite value per point ({len(points)})")
    if np.any(pressure < 0) or np.any(pressure > 1):
        raise ValueError("pressure values must lie in [0, 1]")
    return points, pressure


def make_query(
    points: np.ndarray, pressure: np.ndarray, width: float, spacing: float, n_max: int = 2000
) -> Query:
    """Samples every ``spacing`` px along the path with their ribs and §3.6.1 features."""
    s = arc_length(points)
    n = int(np.clip(round(s[-1] / spacing) + 1, 4, n_max))
    x = resample_polyline(points, n)
    lam = width * np.interp(np.linspace(0, s[-1], n), s, pressure)
    lam = np.maximum(lam, 1.0)
    t = np.gradient(x, axis=0)
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-12)
    left_normal = np.stack([t[:, 1], -t[:, 0]], axis=1)
    l = x + left_normal * lam[:, None] / 2  # noqa: E741
    r = x - left_normal * lam[:, None] / 2
    return Query(x, l, r, lam, matching_features(x, l, r))


@dataclass(frozen=True)
class QueryPixels:
    """Canvas pixels of the query region with their (s, v), and ``beyond``: how far past
    the path's start (< 0) or end (> 0) a pixel of an end cap lies, in half-thicknesses
    (0 along the path)."""

    rows: np.ndarray
    cols: np.ndarray
    s: np.ndarray
    v: np.ndarray
    beyond: np.ndarray


def pixels_uv(
    query: Query, pixels: QueryPixels, origin: tuple[int, int], size, dtype=np.float32
) -> np.ndarray:
    """``(h, w, 2)`` u (sample index over the last) and v of query pixels, on a window of
    ``size`` (h, w) whose top-left is ``origin`` (x, y); NaN off the stroke."""
    uv = np.full((*size, 2), np.nan, dtype)
    rows, cols = pixels.rows - origin[1], pixels.cols - origin[0]
    uv[rows, cols, 0] = pixels.s / max(len(query) - 1, 1)
    uv[rows, cols, 1] = pixels.v
    return uv


def query_pixels(query: Query, shape: tuple[int, int] | None) -> QueryPixels:
    """(s, v) of every pixel within :data:`REACH` half-thicknesses of the path.

    With a canvas ``shape`` only pixels on it; with None, wherever the stroke reaches.
    Each pixel is projected onto the path's segment next to its nearest sample; ``s`` is
    the fractional sample index there, ``v`` the signed distance over the half-thickness.
    """
    x, half = query.x, query.thickness / 2
    reach = REACH * half + 1.0
    x0, y0 = np.floor((x - reach[:, None]).min(axis=0)).astype(int)
    x1, y1 = np.ceil((x + reach[:, None]).max(axis=0)).astype(int)
    if shape is not None:  # clip to a canvas
        x0, y0 = max(x0, 0), max(y0, 0)
        x1, y1 = min(x1, shape[1] - 1), min(y1, shape[0] - 1)
        if x1 < x0 or y1 < y0:
            return QueryPixels(*(np.zeros(0, int),) * 2, *(np.zeros(0),) * 3)
    # Only the band along the path is looked at (a bounding box is mostly empty): a disc of
    # the local reach around every sample, plus half the sample step (+1 px of rounding),
    # covers it.
    H, W = y1 - y0 + 1, x1 - x0 + 1
    band = np.zeros((H, W), bool)
    step = float(np.max(np.linalg.norm(np.diff(x, axis=0), axis=1)))
    discs: dict[int, np.ndarray] = {}
    for (cx, cy), r in zip(
        np.round(x - [x0, y0]).astype(int), np.ceil(reach + step / 2 + 1).astype(int), strict=True
    ):
        if r not in discs:
            yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
            discs[r] = xx * xx + yy * yy <= r * r
        ya, yb, xa, xb = max(cy - r, 0), min(cy + r + 1, H), max(cx - r, 0), min(cx + r + 1, W)
        if ya < yb and xa < xb:
            band[ya:yb, xa:xb] |= discs[r][ya - cy + r : yb - cy + r, xa - cx + r : xb - cx + r]
    rows, cols = np.nonzero(band)
    pixels = np.stack([cols + x0, rows + y0], axis=1).astype(np.float64)
    _, nearest = cKDTree(x).query(pixels)
    best_d = np.full(len(pixels), np.inf)
    best_s = np.zeros(len(pixels))
    best_side = np.zeros(len(pixels))
    best_along = np.zeros(len(pixels))  # px past the path's end along its end segment
    best_lateral = np.zeros(len(pixels))  # signed px off that segment's line (+ left)
    n = len(x)
    for first in (nearest - 1, nearest):  # the segments before and after the nearest sample
        a_idx = np.clip(first, 0, n - 2)
        a, b = x[a_idx], x[a_idx + 1]
        ab = b - a
        length = np.maximum(np.hypot(ab[:, 0], ab[:, 1]), 1e-6)
        t_line = ((pixels - a) * ab).sum(axis=1) / (length * length)
        t = np.clip(t_line, 0, 1)
        foot = a + t[:, None] * ab
        offset = pixels - foot
        d = np.hypot(offset[:, 0], offset[:, 1])
        closer = d < best_d
        best_d = np.where(closer, d, best_d)
        best_s = np.where(closer, a_idx + t, best_s)
        cross = offset[:, 0] * ab[:, 1] - offset[:, 1] * ab[:, 0]  # + on the left
        best_side = np.where(closer, np.sign(cross), best_side)
        # Past the start (first segment, t < 0) or the end (last segment, t > 1).
        past = ((a_idx == 0) & (t_line < 0)) | ((a_idx == n - 2) & (t_line > 1))
        best_along = np.where(closer, np.where(past, (t_line - t) * length, 0.0), best_along)
        best_lateral = np.where(closer, cross / length, best_lateral)
    k = np.arange(n)
    half_at = np.interp(best_s, k, half)
    # In an end cap, v is the offset across the end segment's line and ``beyond`` the
    # distance past it, so the cap's (s, v, beyond) runs on continuously from the body's;
    # a radial v with the side's sign jumped from +|v| to −|v| on the spine's extension,
    # a seam through every cap.
    cap = best_along != 0
    v = np.where(cap, best_lateral, best_side * best_d) / half_at
    beyond = best_along / half_at
    keep = np.hypot(v, beyond) <= REACH
    return QueryPixels(
        pixels[keep, 1].astype(int),
        pixels[keep, 0].astype(int),
        best_s[keep],
        v[keep],
        beyond[keep],
    )
