"""Measures of a spine against truth or against its stroke region (docs/architecture.md §0).

- :func:`spine_distance`: symmetric mean and max distance between two polylines (px);
- :func:`inside_fraction`: share of a spine's length inside the stroke region;
- :func:`principal_span`: the spine's extent along the region's principal axis over the
  region's own extent;
- :func:`centring_offsets`: at each interior spine point, how far the point sits from the
  middle of the region's cross-section along the spine normal, as a fraction of the width.
"""

from __future__ import annotations

import numpy as np

from pipeline.geometry import resample_polyline
from pipeline.vectorize.ribs import spine_normals


def spine_distance(a: np.ndarray, b: np.ndarray, n: int = 500) -> tuple[float, float]:
    """Symmetric mean and max (Hausdorff) distance between two polylines, px."""
    pa, pb = resample_polyline(np.asarray(a, float), n), resample_polyline(np.asarray(b, float), n)
    d = np.linalg.norm(pa[:, None, :] - pb[None, :, :], axis=2)
    mean = 0.5 * (d.min(axis=1).mean() + d.min(axis=0).mean())
    return float(mean), float(max(d.min(axis=1).max(), d.min(axis=0).max()))


def _inside(region: np.ndarray, points: np.ndarray) -> np.ndarray:
    h, w = region.shape
    p = np.round(points).astype(int)
    ok = (p[:, 0] >= 0) & (p[:, 0] < w) & (p[:, 1] >= 0) & (p[:, 1] < h)
    out = np.zeros(len(points), bool)
    out[ok] = region[p[ok, 1], p[ok, 0]]
    return out


def inside_fraction(region: np.ndarray, spine: np.ndarray) -> float:
    """Share of the spine's length (sampled every ~0.5 px) that lies inside ``region``."""
    spine = np.asarray(spine, float)
    length = np.linalg.norm(np.diff(spine, axis=0), axis=1).sum()
    dense = resample_polyline(spine, max(int(2 * length), 2))
    return float(_inside(region, dense).mean())


def principal_span(region: np.ndarray, spine: np.ndarray) -> float:
    """Extent of the spine along the region's principal axis / the region's extent."""
    ys, xs = np.nonzero(region)
    pts = np.stack([xs, ys], axis=1).astype(float)
    mean = pts.mean(axis=0)
    _, _, vt = np.linalg.svd(pts - mean, full_matrices=False)
    t_region = (pts - mean) @ vt[0]
    t_spine = (np.asarray(spine, float) - mean) @ vt[0]
    return float(np.ptp(t_spine) / max(np.ptp(t_region), 1e-9))


def centring_offsets(
    region: np.ndarray, spine: np.ndarray, interior: float = 0.1, step: float = 0.5
) -> np.ndarray:
    """Offset of each interior spine point from the middle of the region's cross-section.

    Along the normal at each spine sample (the first and last ``interior`` share of the
    samples left out), the distances ``a`` and ``b`` to where the region ends on either
    side give the offset ``|a - b| / 2 / (a + b)`` (0 = centred, 0.5 = on the edge).
    """
    spine = np.asarray(spine, float)
    normals = spine_normals(spine)
    n = len(spine)
    keep = np.arange(int(np.ceil(interior * n)), int(np.floor((1 - interior) * n)))
    reach = np.arange(0.0, float(max(region.shape)), step)
    offsets = []
    for i in keep:
        sides = []
        for sign in (1.0, -1.0):
            ray = spine[i] + sign * reach[:, None] * normals[i]
            inside = _inside(region, ray)
            out = np.nonzero(~inside)[0]
            sides.append(reach[out[0]] if len(out) else reach[-1])
        a, b = sides
        offsets.append(abs(a - b) / 2.0 / max(a + b, 1e-9))
    return np.array(offsets)
