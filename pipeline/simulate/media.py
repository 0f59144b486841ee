"""Procedural drawing media swept along known spines.

Three single-stroke media (docs/architecture.md §2; dissertation §3.5.1 captures real ones):

- ``dry_brush``: opaque paint, bristle streaks that break up as the brush runs dry, broken
  edges;
- ``watercolour``: a transparent glaze with pigment pooling at the edges (edge darkening);
- ``charcoal``: opaque dust caught by the peaks of the paper grain;
- ``ink``: solid black with crisp edges, for decorative patterns (§4.4).

:func:`render_stroke` gives per-pixel *coverage* (area fraction of paint, 0–1), *density*
(pigment amount of a glaze) and the *footprint* (where the tool touched the paper); every
texture is a function of sheet millimetres, so the same stroke renders identically at any
resolution (the scene at the simulator's resolution, the truth masks at the decoder's).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numba
import numpy as np
from scipy import ndimage

from pipeline.capture.sheet import Rect
from pipeline.colorimetry.spectra import WAVELENGTHS_NM
from pipeline.morphology import fill_holes
from pipeline.simulate.strokes import SPINE_STEP_MM, StrokeGeometry

BRISTLE_GAP_MM = 1.0
"""Widest paper gap between two marks of one stroke that still counts as inside the stroke."""

DENSITY_LEVELS = np.linspace(0.0, 2.5, 64)
"""Glaze densities at which a medium's reflectance is tabulated."""


@dataclass(frozen=True)
class Medium:
    """A procedural medium: its width range, and whether it is an opaque paint or a glaze."""

    name: str
    width_range_mm: tuple[float, float]
    glaze: bool

    def layer_reflectance(self, paper: np.ndarray) -> np.ndarray:
        """Reflectance of a fully covered pixel at each of :data:`DENSITY_LEVELS`.

        Parameters
        ----------
        paper
            Paper reflectance ``(n_wavelengths,)``.

        Returns
        -------
        ``(len(DENSITY_LEVELS), n_wavelengths)``
        """
        lam = WAVELENGTHS_NM
        if self.glaze:
            # An ultramarine-like absorption band: Beer–Lambert through the glaze, twice.
            k = 0.15 + 1.6 * np.exp(-0.5 * ((lam - 590.0) / 55.0) ** 2)
            return paper[None, :] * np.exp(-2.0 * k[None, :] * DENSITY_LEVELS[:, None])
        base = {
            "dry_brush": 0.045 + 0.02 * (lam - 380.0) / 400.0,
            "charcoal": 0.07 + 0 * lam,
            "ink": 0.035 + 0 * lam,
        }
        return np.repeat(base[self.name][None, :], len(DENSITY_LEVELS), axis=0)


MEDIA: dict[str, Medium] = {
    "dry_brush": Medium("dry_brush", (4.0, 8.0), glaze=False),
    "watercolour": Medium("watercolour", (3.5, 7.0), glaze=True),
    "charcoal": Medium("charcoal", (2.5, 5.0), glaze=False),
    # Decorative patterns (§4.4): solid ink, crisp edges.
    "ink": Medium("ink", (2.4, 3.6), glaze=False),
}


@dataclass(frozen=True)
class StrokeRaster:
    """A stroke rendered into a window: three ``(h, w)`` float32 maps."""

    coverage: np.ndarray
    density: np.ndarray
    footprint: np.ndarray

    def paint_region(self, px_per_mm: float, gap_mm: float = BRISTLE_GAP_MM) -> np.ndarray:
        """The true stroke region: where paint lies, gaps between marks up to ``gap_mm`` closed.

        The footprint alone is not observable: a dry brush touches paper it leaves bare. The
        region a person outlines is the painted pixels (coverage ≥ 0.5) with the paper
        between neighbouring bristle marks counted in, inside the footprint.
        """
        painted = (self.coverage >= 0.5).astype(np.uint8)
        radius = max(1, round(0.5 * gap_mm * px_per_mm))
        disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1,) * 2)
        closed = cv2.morphologyEx(painted, cv2.MORPH_CLOSE, disk, borderType=cv2.BORDER_CONSTANT)
        return fill_holes(closed > 0) & (self.footprint >= 0.5)


def _noise(
    rng: np.random.Generator, shape: tuple[int, int], sigma: tuple[float, float]
) -> np.ndarray:
    """Smooth Gaussian noise with unit standard deviation.

    Very smooth axes are generated on a coarser grid and interpolated, which keeps the
    filter short (the result is just as smooth).
    """
    step = [max(1, int(s // 4)) for s in sigma]
    coarse = tuple(-(-n // k) + 1 for n, k in zip(shape, step, strict=True))
    field = ndimage.gaussian_filter(
        rng.standard_normal(coarse), [s / k for s, k in zip(sigma, step, strict=True)], mode="wrap"
    )
    if step != [1, 1]:
        grid = np.meshgrid(
            *[np.arange(n) / k for n, k in zip(shape, step, strict=True)], indexing="ij"
        )
        field = ndimage.map_coordinates(field, grid, order=1, mode="nearest")
    return (field / field.std()).astype(np.float32)


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-x))


def spine_coordinates(
    spine: np.ndarray, points: np.ndarray, reach: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distance to a dense spine, index of the nearest spine point and side (±1) per point.

    Points beyond ``reach`` get distance ``2 reach`` and index 0 (outside any stroke). The
    spine points are bucketed in square cells ``reach / 2`` wide, so every spine point
    within ``reach`` of a point lies in the 5 × 5 cells around the point's own
    (:func:`_nearest_in_cells`); of equally near spine points the first is taken.
    """
    cell = reach / 2.0
    origin = spine.min(axis=0) - reach
    size = np.floor((spine.max(axis=0) + reach - origin) / cell).astype(np.int64) + 1
    at = np.floor((spine - origin) / cell).astype(np.int64)
    bucket = at[:, 1] * size[0] + at[:, 0]
    order = np.argsort(bucket, kind="stable")
    starts = np.searchsorted(bucket[order], np.arange(size[0] * size[1] + 1))
    tangent = np.gradient(spine, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    return _nearest_in_cells(
        np.ascontiguousarray(spine, np.float64),
        np.ascontiguousarray(tangent, np.float64),
        np.ascontiguousarray(points, np.float64),
        float(reach),
        order,
        starts,
        origin,
        float(cell),
        size,
    )


@numba.njit(cache=True)
def _nearest_in_cells(spine, tangent, points, reach, order, starts, origin, cell, size):
    """Per point the nearest spine point within ``reach`` (distance, index) among the
    5 × 5 buckets around the point's own (``order``: spine indices by bucket, ``starts``:
    each bucket's first position in it), ``(2 reach, 0)`` where there is none, and the
    side of that spine point's ``tangent`` the point lies on."""
    n = len(points)
    dist = np.full(n, 2.0 * reach)
    idx = np.zeros(n, np.int64)
    side = np.empty(n)
    for i in range(n):
        px, py = points[i, 0], points[i, 1]
        cx = int(np.floor((px - origin[0]) / cell))
        cy = int(np.floor((py - origin[1]) / cell))
        best, found = np.inf, -1
        for gy in range(max(cy - 2, 0), min(cy + 3, size[1])):
            for gx in range(max(cx - 2, 0), min(cx + 3, size[0])):
                b = gy * size[0] + gx
                for k in range(starts[b], starts[b + 1]):
                    j = order[k]
                    dx = px - spine[j, 0]
                    dy = py - spine[j, 1]
                    d = dx * dx + dy * dy
                    if d < best or (d == best and j < found):
                        best, found = d, j
        if found >= 0 and best < reach * reach:
            dist[i] = np.sqrt(best)
            idx[i] = found
        j = idx[i]
        side[i] = np.sign(tangent[j, 0] * (py - spine[j, 1]) - tangent[j, 1] * (px - spine[j, 0]))
    return dist, idx, side


def render_stroke(
    stroke: StrokeGeometry, medium: Medium, seed: int, px_per_mm: float, window: Rect
) -> StrokeRaster:
    """Render one stroke into the pixels of ``window`` (mm) at ``px_per_mm``.

    Pixels are parameterised by arc length ``s`` along the spine and normalised offset
    ``v = d / half_width`` across it (the u/v of §3.5.1); textures live on that (s, v)
    grid or on the sheet's mm grid, seeded by ``seed``.
    """
    rng = np.random.default_rng(seed)
    x0, y0, x1, y1 = window
    cols = np.arange(round(x0 * px_per_mm), round(x1 * px_per_mm))
    rows = np.arange(round(y0 * px_per_mm), round(y1 * px_per_mm))
    spine = stroke.spine_mm
    # Only pixels near the stroke are parameterised; the rest of the window stays empty.
    reach = 0.5 * stroke.width_mm * 1.3 + 1.0
    lo, hi = spine.min(axis=0) - reach, spine.max(axis=0) + reach
    cx = (cols + 0.5) / px_per_mm
    cy = (rows + 0.5) / px_per_mm
    ci = np.nonzero((cx >= lo[0]) & (cx <= hi[0]))[0]
    ri = np.nonzero((cy >= lo[1]) & (cy <= hi[1]))[0]
    gx, gy = np.meshgrid(cx[ci], cy[ri])
    points = np.stack([gx.ravel(), gy.ravel()], axis=1)
    dist, idx, side = spine_coordinates(spine, points, reach)
    half = stroke.half_width_mm[idx]
    n_s = len(spine)
    t = idx / max(n_s - 1, 1)
    v = np.clip(side * dist / half, -1.5, 1.5)

    # Texture grids in (s, v): rows along the spine, 160 columns across.
    def sv(grid: np.ndarray) -> np.ndarray:
        return ndimage.map_coordinates(
            grid, [idx, (v + 1.5) / 3.0 * (grid.shape[1] - 1)], order=1, mode="nearest"
        )

    edge_noise = _noise(rng, (n_s, 2), (2.0 / SPINE_STEP_MM, 0))
    roughness = {"dry_brush": 0.06, "watercolour": 0.05, "charcoal": 0.09, "ink": 0.02}[medium.name]
    wobble = edge_noise[idx, (side > 0).astype(int)]
    edge_mm = half * (1.0 + roughness * wobble) - dist
    footprint = np.clip(edge_mm * px_per_mm + 0.5, 0.0, 1.0)
    density = np.ones_like(footprint)

    if medium.name == "dry_brush":
        streaks = _noise(rng, (n_s, 160), (25.0 / SPINE_STEP_MM, 2.5))
        fine = _noise(rng, (n_s, 160), (0.6 / SPINE_STEP_MM, 1.8))
        dryness = -1.6 + 2.2 * t**2.2 + 1.2 * np.clip(np.abs(v) - 0.75, 0, None)
        coverage = footprint * _sigmoid((sv(streaks) + 0.35 * sv(fine) - dryness) / 0.12)
    elif medium.name == "ink":
        coverage = footprint
    elif medium.name == "watercolour":
        pooling = _noise(rng, (n_s, 160), (4.0 / SPINE_STEP_MM, 12.0))
        edge_dark = 0.7 * np.exp(-np.clip(1.0 - np.abs(v), 0, None) / 0.07)
        density = np.clip(0.55 + 0.12 * sv(pooling) + edge_dark, 0.05, DENSITY_LEVELS[-1])
        coverage = footprint
    else:
        grain_step = 0.12
        gh, gw = round((y1 - y0) / grain_step) + 2, round((x1 - x0) / grain_step) + 2
        grain = _noise(rng, (gh, gw), (1.3, 1.3))
        g = ndimage.map_coordinates(
            grain,
            [(points[:, 1] - y0) / grain_step, (points[:, 0] - x0) / grain_step],
            order=1,
            mode="nearest",
        )
        pressure = stroke.pressure[idx]
        coverage = footprint * _sigmoid((pressure - 0.45 + 0.35 * g) / 0.1)

    shape = (len(rows), len(cols))
    sub = (slice(ri[0], ri[-1] + 1), slice(ci[0], ci[-1] + 1)) if len(ri) and len(ci) else None

    def place(values: np.ndarray, fill: float) -> np.ndarray:
        full = np.full(shape, fill, np.float32)
        if sub is not None:
            full[sub] = values.reshape(len(ri), len(ci))
        return full

    return StrokeRaster(
        coverage=place(coverage, 0.0), density=place(density, 1.0), footprint=place(footprint, 0.0)
    )


def combine(rasters: list[StrokeRaster]) -> StrokeRaster:
    """Several strokes of one exemplar (a branch and its leaves) as one raster (union)."""
    return StrokeRaster(
        coverage=np.maximum.reduce([r.coverage for r in rasters]),
        density=np.maximum.reduce([r.density for r in rasters]),
        footprint=np.maximum.reduce([r.footprint for r in rasters]),
    )
