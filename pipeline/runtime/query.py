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

from pipeline.geometry import arc_length, resample_polyline, unit_tangents
from pipeline.library.features import matching_features

MAX_COORDINATE_PX = 16384
"""A path's coordinates lie within ± this (a canvas is at most this wide)."""
REACH = 1.15
"""Pixels up to this many half-thicknesses from the spine belong to the query region."""
PROJECTION_CHUNK = 8192
"""Pixels projected onto the path at a time (64 KB per temporary)."""
PARAMETER_SMOOTHING = 0.6
"""σ of the Gaussian the path is smoothed with for ``s``, in half-thicknesses: its tightest
turn then has a radius of about one half-thickness (:func:`query_pixels`)."""
PASS_GAP = 2
"""Samples without cover after which the next sample covering a pixel starts a new pass of
the path over it (:func:`_nearest_samples`)."""
SMOOTHING_TOLERANCE = 0.5
"""Sample steps: a smoothed path within this of the path leaves ``s`` to the path's own
ribs."""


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
    if np.abs(points).max() > MAX_COORDINATE_PX:
        raise ValueError(f"a point lies beyond {MAX_COORDINATE_PX} px")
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


def typical_thickness(points: np.ndarray, pressure: np.ndarray, width: float) -> float:
    """The median of ``width × pressure`` over the path's arc length, px."""
    s = arc_length(points)
    return float(width * np.median(np.interp(np.linspace(0, s[-1], 257), s, pressure)))


def make_query(
    points: np.ndarray, pressure: np.ndarray, width: float, spacing: float, n_max: int = 2000
) -> Query:
    """Samples every ``spacing`` px along the path with their ribs and §3.6.1 features."""
    s = arc_length(points)
    n = int(np.clip(round(s[-1] / spacing) + 1, 4, n_max))
    x = resample_polyline(points, n)
    lam = width * np.interp(np.linspace(0, s[-1], n), s, pressure)
    lam = np.maximum(lam, 1.0)
    left_normal = left_normals(x)
    l = x + left_normal * lam[:, None] / 2  # noqa: E741
    r = x - left_normal * lam[:, None] / 2
    return Query(x, l, r, lam, matching_features(x, l, r))


def left_normals(x: np.ndarray) -> np.ndarray:
    """``(n, 2)`` unit left normals ``(t_y, −t_x)`` of the path's samples, as in the library."""
    t = unit_tangents(x)
    return np.stack([t[:, 1], -t[:, 0]], axis=1)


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
    Each pixel is projected onto the path's segment next to its nearest sample: ``v`` is
    the signed distance there over the half-thickness, so the outline is the path's.
    ``s``, the fractional sample index, is where the pixel lies on the ribs swept along
    the path smoothed at the scale of its thickness (:func:`smoothed_path`,
    :func:`_rib_sweep`): projected, every pixel of a corner's outer wedge lands on the
    corner's one sample, and that sample's rib went round the corner as concentric rings
    (on a gentle curve, as a step at every sample); where the path turns tighter than the
    stroke is wide, the ribs of the path itself would cross inside the stroke. Where the
    path comes back over a place it covered, a pixel within the later pass's
    half-thickness belongs to that pass (:func:`_nearest_samples`).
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
    H, W = y1 - y0 + 1, x1 - x0 + 1
    step = float(np.max(np.linalg.norm(np.diff(x, axis=0), axis=1)))
    radii = np.ceil(reach + step / 2 + 1)
    body = half if _crosses_itself(x, half) else None
    nearest_d2, nearest_k = _nearest_samples(x - [x0, y0], radii, (H, W), body)
    rows, cols = np.nonzero(np.isfinite(nearest_d2))
    px, py = (cols + x0).astype(np.float64), (rows + y0).astype(np.float64)
    nearest = nearest_k[rows, cols]
    smooth = smoothed_path(x, half)
    if np.max(np.linalg.norm(smooth - x, axis=1)) > SMOOTHING_TOLERANCE * step:
        nearest_smooth = _descend(px, py, nearest, smooth)
    else:  # the path's own ribs are as good
        smooth, nearest_smooth = x, nearest
    s, v, beyond = np.empty(len(px)), np.empty(len(px)), np.empty(len(px))
    path = _Segments.of(x)
    frame = path if smooth is x else _Segments.of(smooth)
    # In chunks: some forty temporaries of a chunk stay in the heap and the cache, where
    # whole-band ones (0.5 MB each) were fresh pages each stroke, 5000 page faults.
    for a in range(0, len(px), PROJECTION_CHUNK):
        b = a + PROJECTION_CHUNK
        projected, v[a:b], beyond[a:b] = _project(px[a:b], py[a:b], nearest[a:b], path, half)
        swept = _rib_sweep(px[a:b], py[a:b], nearest_smooth[a:b], frame)
        # An end cap keeps its end's sample; a pixel no rib of its two segments passes
        # through (where ribs cross, inside a turn tighter than the smoothing) its projection.
        cap = beyond[a:b] != 0
        s[a:b] = np.where(~cap & np.isfinite(swept), swept, projected)
    keep = v * v + beyond * beyond <= REACH * REACH
    return QueryPixels(rows[keep] + y0, cols[keep] + x0, s[keep], v[keep], beyond[keep])


def smoothed_path(x: np.ndarray, half: np.ndarray) -> np.ndarray:
    """The evenly spaced samples ``x`` under a Gaussian along the path of σ =
    :data:`PARAMETER_SMOOTHING` × the half-thickness at each sample.

    Beyond the ends the path is continued by point reflection through its end samples,
    which keeps both ends and any straight stretch in place.

    >>> line = np.stack([np.arange(10.0), np.zeros(10)], axis=1)
    >>> bool(np.allclose(smoothed_path(line, np.full(10, 4.0)), line))
    True
    """
    n = len(x)
    step = float(np.median(np.linalg.norm(np.diff(x, axis=0), axis=1)))
    sigma = np.maximum(PARAMETER_SMOOTHING * half / max(step, 1e-9), 1e-3)  # in samples
    m = min(int(np.ceil(3 * sigma.max())), n - 1)
    if m < 1:
        return x
    padded = np.concatenate([2 * x[0] - x[m:0:-1], x, 2 * x[-1] - x[-2 : -m - 2 : -1]])
    total, weight = np.zeros_like(x), np.zeros(n)
    for d in range(-m, m + 1):
        w = np.exp(-0.5 * (d / sigma) ** 2)
        total += w[:, None] * padded[m + d : m + d + n]
        weight += w
    return total / weight[:, None]


def _nearest_samples(
    centres: np.ndarray, radii: np.ndarray, size: tuple[int, int], body: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Squared distance to the nearest of ``centres`` (x, y px on a window of ``size``)
    and its index, for the pixels within its radius of some centre (inf elsewhere).

    Only the band along the path is looked at (a bounding box is mostly empty): a disc of
    the local reach around every sample, plus half the sample step (+1 px of rounding),
    covers it. Painting the discs keeps each pixel's nearest sample as well (the band and
    then a k-d tree query of its pixels took 2.5x as long).

    With ``body`` (px per sample), a path that comes back over itself lays its later pass
    over the earlier one: the samples covering a pixel fall into passes (runs of samples
    without a gap of more than :data:`PASS_GAP`), and of the passes whose nearest sample
    lies within its ``body`` radius the last one gives the pixel its sample (the nearest
    sample's pass elsewhere; the distance stays the nearest sample's). By the nearest
    sample alone each pixel of a crossing would take whichever pass is nearer, and the two
    would meet along a straight cut.
    """
    H, W = size
    nearest_d2 = np.full((H, W), np.inf)
    nearest_k = np.zeros((H, W), np.int64)
    if body is not None:
        last_cover = np.full((H, W), -(PASS_GAP + 1), np.int64)
        pass_d2 = np.full((H, W), np.inf)
        latest_k = np.full((H, W), -1, np.int64)
        body2 = body * body
    row_d2 = (np.arange(H)[None, :] - centres[:, 1:]) ** 2  # (n, H): every sample's rows
    col_d2 = (np.arange(W)[None, :] - centres[:, :1]) ** 2
    # d2 <= r² and d2 < the nearest so far, as one comparison against the smaller bound.
    bound = np.nextafter(radii * radii, np.inf)
    for k, ((cx, cy), r) in enumerate(zip(centres, radii, strict=True)):
        ya, yb = max(int(np.floor(cy - r)), 0), min(int(np.ceil(cy + r)) + 1, H)
        xa, xb = max(int(np.floor(cx - r)), 0), min(int(np.ceil(cx + r)) + 1, W)
        if ya >= yb or xa >= xb:
            continue
        d2 = row_d2[k, ya:yb, None] + col_d2[k, None, xa:xb]
        window = nearest_d2[ya:yb, xa:xb]
        closer = d2 < np.minimum(window, bound[k])
        np.copyto(window, d2, where=closer)
        np.copyto(nearest_k[ya:yb, xa:xb], k, where=closer)
        if body is not None:
            covered = d2 <= bound[k]
            last, run = last_cover[ya:yb, xa:xb], pass_d2[ya:yb, xa:xb]
            run[covered & (k - last > PASS_GAP)] = np.inf  # a new pass begins here
            nearer = covered & (d2 < run)
            np.copyto(run, d2, where=nearer)
            np.copyto(latest_k[ya:yb, xa:xb], k, where=nearer & (d2 <= body2[k]))
            np.copyto(last, k, where=covered)
    if body is not None:
        nearest_k = np.where(latest_k >= 0, latest_k, nearest_k)
    return nearest_d2, nearest_k


def _crosses_itself(x: np.ndarray, half: np.ndarray) -> bool:
    """Whether the path comes back over itself: two samples whose half-thicknesses
    overlap though they lie farther apart along the path than twice that."""
    s = arc_length(x)
    pairs = cKDTree(x).query_pairs(2 * float(half.max()), output_type="ndarray")
    if not len(pairs):
        return False
    i, j = pairs[:, 0], pairs[:, 1]
    reach = half[i] + half[j]
    apart = np.linalg.norm(x[i] - x[j], axis=1) < reach
    return bool(np.any(apart & (np.abs(s[i] - s[j]) > 2 * reach)))


def _descend(px: np.ndarray, py: np.ndarray, start: np.ndarray, x: np.ndarray) -> np.ndarray:
    """For each pixel, the sample of ``x`` nearest to it locally: from ``start``, step to
    the neighbouring sample while it is nearer (the pixels still moving, each round)."""
    k = start.copy()
    d2 = (px - x[k, 0]) ** 2 + (py - x[k, 1]) ** 2
    moving = np.arange(len(k))
    while moving.size:
        moved = np.zeros(len(moving), bool)
        for step in (-1, 1):
            candidate = np.clip(k[moving] + step, 0, len(x) - 1)
            c2 = (px[moving] - x[candidate, 0]) ** 2 + (py[moving] - x[candidate, 1]) ** 2
            nearer = c2 < d2[moving]
            k[moving[nearer]], d2[moving[nearer]] = candidate[nearer], c2[nearer]
            moved |= nearer
        moving = moving[moved]
    return k


def _rib_sweep(px: np.ndarray, py: np.ndarray, nearest: np.ndarray, ribs: _Segments) -> np.ndarray:
    """Fractional sample index of pixels on the ribs swept along a path.

    Between samples a and a + 1 the rib runs along the normal interpolated linearly
    between theirs, so the ribs sweep on around every sample without a gap: a projection
    onto the segments leaves a wedge of one ``s`` outside every turn. For each of the
    segments before and after a pixel's ``nearest`` sample, the ``t`` in [0, 1] whose rib
    passes through the pixel solves ``(q − t D) × (n_a + t Δn) = 0`` (q the pixel from
    sample a, D the segment), a quadratic; the root whose rib meets the path nearer the
    pixel wins. NaN where no rib of those segments passes through the pixel.

    >>> line = _Segments.of(np.stack([np.arange(5.0), np.zeros(5)], axis=1))
    >>> swept = _rib_sweep(np.array([1.25, 2.5]), np.array([3.0, -2.0]), np.array([1, 2]), line)
    >>> [round(float(s), 6) for s in swept]
    [1.25, 2.5]
    """
    n = len(ribs.sx)
    best_s, best_offset = np.full(len(px), np.nan), np.full(len(px), np.inf)
    for first in (nearest - 1, nearest):
        a = np.clip(first, 0, n - 2)
        dx, dy = ribs.dx[a], ribs.dy[a]
        nx, ny = ribs.nx[a], ribs.ny[a]
        mx, my = ribs.nx[a + 1] - nx, ribs.ny[a + 1] - ny
        qx, qy = px - ribs.sx[a], py - ribs.sy[a]
        c2 = mx * dy - my * dx
        c1 = (qx * my - qy * mx) - (dx * ny - dy * nx)
        c0 = qx * ny - qy * nx
        root = np.sqrt(np.maximum(c1 * c1 - 4 * c2 * c0, 0.0))
        # The roots as half_sum / c2 and c0 / half_sum, neither by a difference of near-equals.
        half_sum = -0.5 * (c1 + np.where(c1 >= 0, root, -root))
        with np.errstate(divide="ignore", invalid="ignore"):
            for t in (np.where(np.abs(c2) > 1e-12, half_sum / c2, np.nan), c0 / half_sum):
                inside = (t >= -1e-9) & (t <= 1 + 1e-9)
                t = np.clip(np.where(inside, t, 0.0), 0.0, 1.0)
                off_x, off_y = qx - t * dx, qy - t * dy
                offset = off_x * off_x + off_y * off_y  # squared distance along the rib
                better = inside & (offset < best_offset)
                best_offset = np.where(better, offset, best_offset)
                best_s = np.where(better, a + t, best_s)
    return best_s


@dataclass(frozen=True)
class _Segments:
    """A path's samples, segments and unit left normals, one coordinate per array (numpy's
    ``(m, 2)`` gathers and axis-1 sums cost several times the same work on flat arrays)."""

    sx: np.ndarray
    sy: np.ndarray
    dx: np.ndarray
    dy: np.ndarray
    length: np.ndarray
    nx: np.ndarray
    ny: np.ndarray

    @classmethod
    def of(cls, x: np.ndarray) -> _Segments:
        sx, sy = x[:, 0].copy(), x[:, 1].copy()
        dx, dy = np.diff(sx), np.diff(sy)
        normal = left_normals(x)
        length = np.maximum(np.sqrt(dx * dx + dy * dy), 1e-6)
        return cls(sx, sy, dx, dy, length, normal[:, 0].copy(), normal[:, 1].copy())


def _project(
    px: np.ndarray, py: np.ndarray, nearest: np.ndarray, path: _Segments, half: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(s, v, beyond)`` of pixels at ``(px, py)``, projected onto the path segments
    before and after each one's ``nearest`` sample."""
    sx, sy, seg_x, seg_y, seg_length = path.sx, path.sy, path.dx, path.dy, path.length
    best_d = np.full(len(px), np.inf)
    best_s = np.zeros(len(px))
    best_side = np.zeros(len(px))
    best_along = np.zeros(len(px))  # px past the path's end along its end segment
    best_lateral = np.zeros(len(px))  # signed px off that segment's line (+ left)
    n = len(sx)
    for first in (nearest - 1, nearest):  # the segments before and after the nearest sample
        a_idx = np.clip(first, 0, n - 2)
        ab_x, ab_y, length = seg_x[a_idx], seg_y[a_idx], seg_length[a_idx]
        rel_x, rel_y = px - sx[a_idx], py - sy[a_idx]
        t_line = (rel_x * ab_x + rel_y * ab_y) / (length * length)
        t = np.clip(t_line, 0, 1)
        off_x, off_y = rel_x - t * ab_x, rel_y - t * ab_y
        d = np.sqrt(off_x * off_x + off_y * off_y)
        closer = d < best_d
        best_d = np.where(closer, d, best_d)
        best_s = np.where(closer, a_idx + t, best_s)
        cross = off_x * ab_y - off_y * ab_x  # + on the left
        best_side = np.where(closer, np.sign(cross), best_side)
        # Past the start (first segment, t < 0) or the end (last segment, t > 1).
        past = ((a_idx == 0) & (t_line < 0)) | ((a_idx == n - 2) & (t_line > 1))
        best_along = np.where(closer, np.where(past, (t_line - t) * length, 0.0), best_along)
        best_lateral = np.where(closer, cross / length, best_lateral)
    half_at = np.interp(best_s, np.arange(n), half)
    # In an end cap, v is the offset across the end segment's line and ``beyond`` the
    # distance past it, so the cap's (s, v, beyond) runs on continuously from the body's;
    # a radial v with the side's sign jumped from +|v| to −|v| on the spine's extension,
    # a seam through every cap.
    cap = best_along != 0
    v = np.where(cap, best_lateral, best_side * best_d) / half_at
    return best_s, v, best_along / half_at
