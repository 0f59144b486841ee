"""Spine solvers (dissertation §4.4.2 and §3.5.1) behind one registry and dispatcher.

- ``dijkstra_etf`` (DecoBrush, §4.4.2): the shortest path between two end points on the
  pixel grid, edges to the 32 primitive neighbours within 3 px, each weighted
  ``w = |v| (1 + w_f (1 - f^p) + w_c (1 - c) + w_d (1 - DT / DT_max))`` with
  ``f = |v̂ · ETF(midpoint)|``, ``c = |ETF(a) · ETF(b)|`` (the flow bends little along the
  edge) and the centring term of docs/architecture.md §5 (``DT`` the distance transform of the
  stroke region: the ETF inside a brush stroke says which way to go, not where across the
  width). The penalties are charged per unit length, so long hops are not cheaper.
  The graph is the band around the stroke; Dijkstra runs in compiled code (numba) with
  edges computed on the fly, then a quartic polynomial in arc length smooths the path.
- ``hand_drawn`` (RealBrush, §3.5.1): a rough polyline drawn by a person, smoothed.

:func:`solve_spine` dispatches; :func:`resample_spine` spaces samples evenly (30–100).
"""

from __future__ import annotations

import heapq
from collections.abc import Callable
from dataclasses import dataclass
from math import gcd

import cv2
import numba
import numpy as np
from scipy import ndimage

from pipeline.geometry import arc_length, resample_polyline


def _primitive_offsets(reach: int = 3) -> np.ndarray:
    """The 32 primitive grid vectors ``(dx, dy)`` with ``max(|dx|, |dy|) <= 3``."""
    return np.array(
        [
            (dx, dy)
            for dy in range(-reach, reach + 1)
            for dx in range(-reach, reach + 1)
            if (dx, dy) != (0, 0) and gcd(abs(dx), abs(dy)) == 1
        ],
        dtype=np.int64,
    )


OFFSETS = _primitive_offsets()
"""Edge directions of the spine graph (§4.4.2: neighbours in about 32 directions)."""


@dataclass(frozen=True)
class SpineWeights:
    """Weights of the edge cost (``params.yaml: vectorize``)."""

    w_f: float = 10.0
    w_c: float = 3.0
    p: float = 4.0
    w_d: float = 10.0


def edge_cost(length, f, c, coherence, centred, w_f, w_c, p, w_d):
    """§4.4.2 edge weight with the penalties per unit length.

    ``|v| (1 + k (w_f (1 - f^p) + w_c (1 - c)) + w_d (1 - centred))``, ``k`` the local
    coherence of the flow: where the ETF is noise (charcoal grain, flat paint) its terms
    fade out instead of sending the path on a zigzag.

    Plain arithmetic, so the same function runs on numpy arrays (the baseline graph) and
    inside the compiled solver.
    """
    flow = w_f * (1.0 - f**p) + w_c * (1.0 - c)
    return length * (1.0 + coherence * flow + w_d * (1.0 - centred))


_edge_cost_jit = numba.njit(cache=True, inline="always")(edge_cost)


@numba.njit(cache=True)
def _dijkstra_band(band, tx, ty, coherence, centred, offsets, start, goal, w_f, w_c, p, w_d):
    """Dijkstra on the band's pixel grid with edges computed on the fly; predecessor map."""
    h, w = band.shape
    n = h * w
    dist = np.full(n, np.inf)
    pred = np.full(n, -1, np.int64)
    done = np.zeros(n, np.bool_)
    dist[start] = 0.0
    heap = [(0.0, start)]
    n_off = offsets.shape[0]
    lengths = np.sqrt((offsets[:, 0] ** 2 + offsets[:, 1] ** 2).astype(np.float64))
    while len(heap) > 0:
        d, node = heapq.heappop(heap)
        if done[node]:
            continue
        done[node] = True
        if node == goal:
            break
        y, x = node // w, node % w
        for k in range(n_off):
            dx, dy = offsets[k, 0], offsets[k, 1]
            x2, y2 = x + dx, y + dy
            if x2 < 0 or y2 < 0 or x2 >= w or y2 >= h or not band[y2, x2]:
                continue
            xm, ym = (2 * x + dx) // 2, (2 * y + dy) // 2
            if not band[ym, xm]:
                continue
            node2 = y2 * w + x2
            if done[node2]:
                continue
            length = lengths[k]
            f = abs(dx * tx[ym, xm] + dy * ty[ym, xm]) / length
            c = abs(tx[y, x] * tx[y2, x2] + ty[y, x] * ty[y2, x2])
            cost = _edge_cost_jit(
                length, f, c, coherence[ym, xm], centred[ym, xm], w_f, w_c, p, w_d
            )
            nd = d + cost
            if nd < dist[node2]:
                dist[node2] = nd
                pred[node2] = node
                heapq.heappush(heap, (nd, node2))
    return dist, pred


@dataclass(frozen=True)
class SpineGraph:
    """What the Dijkstra solver needs, prepared once per exemplar (the UI re-solves often)."""

    band: np.ndarray
    tangent: np.ndarray
    coherence: np.ndarray
    centred: np.ndarray


def spine_graph(mask: np.ndarray, tangent: np.ndarray, band_px: int = 3) -> SpineGraph:
    """Band around the stroke region, its ETF and the centring field (local ``DT / DT_max``)."""
    region = mask.astype(np.uint8)
    band = cv2.dilate(region, np.ones((2 * band_px + 1,) * 2, np.uint8)) > 0
    dt = cv2.distanceTransform(region, cv2.DIST_L2, 5)
    # Medialness relative to the local width (1 on the medial axis of thin and wide parts
    # alike): DT over the largest DT within one maximal radius.
    local_max = disc_maximum(dt, 2 * int(np.ceil(dt.max())) + 1)
    centred = dt / np.maximum(local_max, 1e-6)
    return SpineGraph(
        band,
        np.ascontiguousarray(tangent),
        flow_coherence(tangent).astype(np.float64),
        centred.astype(np.float64),
    )


def disc_maximum(image: np.ndarray, diameter: int) -> np.ndarray:
    """``image`` dilated by OpenCV's elliptical element of an odd ``diameter``, as the largest
    of its dilations by the element's nested centred rectangles (each separable).

    The same values as ``cv2.dilate`` with the ellipse (whose rows shorten away from the
    centre, so the rectangles' union is the ellipse), in about half the time.
    """
    if diameter % 2 == 0:
        raise ValueError(f"an elliptical element is centred at an odd diameter, not {diameter}")
    element = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (diameter, diameter)) > 0
    centre = diameter // 2
    half_widths = element.sum(axis=1) // 2  # per row; every row of the ellipse is centred
    rows = element.any(axis=1)
    out = None
    for half_width in np.unique(half_widths[rows]):
        half_height = np.abs(np.flatnonzero(rows & (half_widths >= half_width)) - centre).max()
        rectangle = np.ones((2 * half_height + 1, 2 * half_width + 1), np.uint8)
        dilated = cv2.dilate(image, rectangle)
        out = dilated if out is None else np.maximum(out, dilated, out=out)
    return out


def flow_coherence(tangent: np.ndarray, sigma_px: float = 3.0) -> np.ndarray:
    """How consistent the flow's orientation is around each pixel, 0 (noise) to 1.

    The magnitude of the Gaussian-averaged doubled-angle vector ``(cos 2θ, sin 2θ)``
    (orientation, not direction, so opposite tangents agree).
    """
    tx, ty = tangent[..., 0], tangent[..., 1]
    doubled = [tx * tx - ty * ty, 2 * tx * ty]
    c2, s2 = (cv2.GaussianBlur(d.astype(np.float32), (0, 0), sigma_px) for d in doubled)
    return np.clip(np.hypot(c2, s2), 0.0, 1.0)


def shortest_path(
    graph: SpineGraph, start_xy: np.ndarray, end_xy: np.ndarray, weights: SpineWeights
) -> tuple[np.ndarray, float]:
    """The minimum-cost pixel path between two points (both inside the band).

    Returns
    -------
    path
        ``(n, 2)`` pixel centres ``(x, y)`` from start to end.
    cost
        Its total cost.
    """
    w = graph.band.shape[1]
    sx, sy = snap_to_band(graph.band, start_xy)
    ex, ey = snap_to_band(graph.band, end_xy)
    dist, pred = _dijkstra_band(
        graph.band,
        graph.tangent[..., 0].astype(np.float64),
        graph.tangent[..., 1].astype(np.float64),
        graph.coherence,
        graph.centred,
        OFFSETS,
        sy * w + sx,
        ey * w + ex,
        weights.w_f,
        weights.w_c,
        weights.p,
        weights.w_d,
    )
    goal = ey * w + ex
    if not np.isfinite(dist[goal]):
        raise ValueError("the end points are not connected inside the stroke region")
    nodes = [goal]
    while nodes[-1] != sy * w + sx:
        nodes.append(int(pred[nodes[-1]]))
    nodes = np.array(nodes[::-1])
    return np.stack([nodes % w, nodes // w], axis=1).astype(np.float64), float(dist[goal])


def snap_to_band(band: np.ndarray, point_xy: np.ndarray) -> tuple[int, int]:
    """The band pixel nearest to a point (a click just off the stroke lands on it)."""
    ys, xs = np.nonzero(band)
    k = int(np.argmin((xs - point_xy[0]) ** 2 + (ys - point_xy[1]) ** 2))
    return int(xs[k]), int(ys[k])


def fit_polynomial(
    path: np.ndarray, degree: int = 4, n_eval: int = 400, smooth: np.ndarray | None = None
) -> tuple[np.ndarray, float]:
    """Polynomial ``(x(t), y(t))`` of ``degree`` in normalised arc length through a pixel path.

    §4.4.2: "we fit a quartic polynomial to the vertices of the polyline" (``degree=4``).
    The end points are weighted heavily so the curve starts and ends where the annotator
    clicked; a Chebyshev basis keeps higher degrees well conditioned. ``smooth`` is the
    misfit reference (the path smoothed over :data:`MISFIT_SMOOTHING_PX`), passed in when
    several degrees are tried on one path.

    Returns
    -------
    curve
        ``(n_eval, 2)`` points of the fitted polynomial.
    misfit_px
        Largest distance (px) between the curve and the path smoothed over
        :data:`MISFIT_SMOOTHING_PX` (pixel-scale zigzags of the path do not count; a bend
        the polynomial cannot follow does).
    """
    s = arc_length(path)
    t = 2.0 * s / max(s[-1], 1e-9) - 1.0
    weight = np.ones(len(t))
    weight[[0, -1]] = 100.0
    basis = np.polynomial.chebyshev.chebvander(t, degree)
    coef, *_ = np.linalg.lstsq(basis * weight[:, None], path * weight[:, None], rcond=None)
    curve = np.polynomial.chebyshev.chebvander(np.linspace(-1, 1, n_eval), degree) @ coef
    if smooth is None:
        smooth = smooth_polyline(path, MISFIT_SMOOTHING_PX)
    d = np.linalg.norm(smooth[:, None, :] - curve[None, ::2, :], axis=2).min(axis=1)
    return curve, float(d.max())


MISFIT_SMOOTHING_PX = 12.0


def smooth_polyline(points: np.ndarray, sigma_px: float = 4.0) -> np.ndarray:
    """A polyline resampled every px and Gaussian-smoothed, its end points kept in place.

    §3.5.1: the user's rough spine "is smoothed and discretized". The ends are extended by
    point reflection, so smoothing does not pull them inward.
    """
    s = arc_length(points)
    dense = resample_polyline(points, max(int(np.ceil(s[-1])) + 1, 2))
    pad = min(len(dense) - 1, int(3 * sigma_px))
    if pad < 1:
        return dense
    head = 2 * dense[0] - dense[pad:0:-1]
    tail = 2 * dense[-1] - dense[-2 : -pad - 2 : -1]
    extended = np.concatenate([head, dense, tail])
    smooth = ndimage.gaussian_filter1d(extended, sigma_px, axis=0, mode="nearest")
    return smooth[pad : pad + len(dense)]


@dataclass(frozen=True)
class SpineResult:
    """A solved spine: a dense smooth curve (exemplar px) and how it was obtained."""

    curve: np.ndarray
    method: str
    fit: str
    fit_residual_px: float
    path_cost: float | None


def dijkstra_etf(
    graph: SpineGraph,
    *,
    start: np.ndarray,
    end: np.ndarray,
    weights: SpineWeights,
    max_fit_residual_px: float = 5.0,
) -> SpineResult:
    """§4.4.2 main branch between two end points; quartic fit, smoothed path if it misfits.

    A click just off the stroke region (a faint tail the mask missed) is honoured: the path
    runs from the nearest band pixel and is joined to the clicked point.
    """
    path, cost = shortest_path(graph, start, end, weights)
    if np.linalg.norm(path[0] - start) > 1.0:
        path = np.vstack([start, path])
    if np.linalg.norm(path[-1] - end) > 1.0:
        path = np.vstack([path, end])
    fits = []
    smooth = smooth_polyline(path, MISFIT_SMOOTHING_PX)  # the misfit reference, once per path
    for degree in FIT_DEGREES:
        curve, misfit = fit_polynomial(path, degree, smooth=smooth)
        fits.append((misfit, degree, curve))
        if misfit <= max_fit_residual_px:
            break
    misfit, degree, curve = fits[-1] if fits[-1][0] <= max_fit_residual_px else min(fits)
    if misfit <= CURL_MISFIT_PX:
        fit = "quartic" if degree == 4 else f"polynomial degree {degree}"
        return SpineResult(curve, "dijkstra_etf", fit, misfit, cost)
    # A curl no polynomial of these degrees follows keeps the (smoothed) path instead.
    return SpineResult(smooth_polyline(path, 8.0), "dijkstra_etf", "smoothed", misfit, cost)


FIT_DEGREES = (4, 5, 6, 7, 8)
"""The quartic of §4.4.2 first; higher degrees only where it misfits (S-bends, curls)."""
CURL_MISFIT_PX = 8.0
"""Beyond this misfit of the best polynomial the path itself (smoothed) is the spine."""


def hand_drawn(polyline: np.ndarray, *, sigma_px: float = 4.0) -> SpineResult:
    """§3.5.1 rough spine drawn by a person, smoothed."""
    return SpineResult(
        smooth_polyline(np.asarray(polyline, float), sigma_px), "hand_drawn", "smoothed", 0.0, None
    )


SPINE_SOLVERS: dict[str, Callable[..., SpineResult]] = {
    "dijkstra_etf": dijkstra_etf,
    "hand_drawn": hand_drawn,
}
"""Spine solver name → function."""


def solve_spine(method: str, *args, **kwargs) -> SpineResult:
    """Solve a spine with one of :data:`SPINE_SOLVERS`."""
    if method not in SPINE_SOLVERS:
        raise ValueError(
            f"unknown spine solver {method!r}; choose one of {', '.join(SPINE_SOLVERS)}"
        )
    return SPINE_SOLVERS[method](*args, **kwargs)


def resample_spine(
    curve: np.ndarray, spacing_px: float, n_min: int = 30, n_max: int = 100
) -> np.ndarray:
    """Spine samples every ``spacing_px`` along the curve, between ``n_min`` and ``n_max``."""
    length = arc_length(curve)[-1]
    n = int(np.clip(round(length / spacing_px) + 1, n_min, n_max))
    return resample_polyline(curve, n)
