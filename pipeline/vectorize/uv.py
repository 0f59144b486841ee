"""The uv parameterisation of an exemplar (dissertation §3.5.1) by multilevel B-splines.

u ∈ [0, 1] runs along the spine (arc length), v ∈ [-1, 1] across each rib from its left to
its right outline point. Both are known on the ribs and interpolated to every stroke pixel
with Multilevel B-spline Approximation (Lee, Wolberg & Shin 1997; the dissertation uses
the MBA library [53]): a hierarchy of uniform cubic B-spline lattices, each fitted to what
the coarser ones leave unexplained, so the result is smooth, follows the data closely
where it is dense and extends smoothly past it (the stroke's end caps).
"""

from __future__ import annotations

import numpy as np


def _bspline_basis(t: np.ndarray) -> np.ndarray:
    """The four uniform cubic B-spline weights at fractional positions ``t`` → ``(..., 4)``."""
    return np.stack(
        [
            (1 - t) ** 3 / 6,
            (3 * t**3 - 6 * t**2 + 4) / 6,
            (-3 * t**3 + 3 * t**2 + 3 * t + 1) / 6,
            t**3 / 6,
        ],
        axis=-1,
    )


def _lattice_coords(x: np.ndarray, size: float, cells: int) -> tuple[np.ndarray, np.ndarray]:
    """Lattice cell index and fraction of positions ``x`` in ``[0, size]`` over ``cells`` cells."""
    s = np.clip(x / size * cells, 0.0, cells - 1e-9)
    i = np.floor(s).astype(np.int64)
    return i, s - i


def _ba_level(
    points: np.ndarray, values: np.ndarray, shape: tuple[int, int], cells: tuple[int, int]
):
    """One B-spline approximation lattice ``(cy + 3, cx + 3)`` (Lee et al. 1997, eq. 5)."""
    h, w = shape
    cy, cx = cells
    ix, fx = _lattice_coords(points[:, 0], w, cx)
    iy, fy = _lattice_coords(points[:, 1], h, cy)
    bx, by = _bspline_basis(fx), _bspline_basis(fy)
    weights = by[:, :, None] * bx[:, None, :]  # (n, 4, 4): w_kl
    sum_sq = np.sum(weights**2, axis=(1, 2))
    phi = weights * (values / sum_sq)[:, None, None]
    rows = iy[:, None, None] + np.arange(4)[None, :, None]
    cols = ix[:, None, None] + np.arange(4)[None, None, :]
    flat = (rows * (cx + 3) + cols).ravel()
    size = (cy + 3) * (cx + 3)
    delta = np.bincount(flat, (weights**2 * phi).ravel(), size)
    omega = np.bincount(flat, (weights**2).ravel(), size)
    lattice = np.where(omega > 0, delta / np.maximum(omega, 1e-300), 0.0)
    return lattice.reshape(cy + 3, cx + 3)


def _evaluate_points(lattice: np.ndarray, points: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    cy, cx = lattice.shape[0] - 3, lattice.shape[1] - 3
    ix, fx = _lattice_coords(points[:, 0], shape[1], cx)
    iy, fy = _lattice_coords(points[:, 1], shape[0], cy)
    bx, by = _bspline_basis(fx), _bspline_basis(fy)
    rows = iy[:, None, None] + np.arange(4)[None, :, None]
    cols = ix[:, None, None] + np.arange(4)[None, None, :]
    return np.sum(by[:, :, None] * bx[:, None, :] * lattice[rows, cols], axis=(1, 2))


def _evaluate_grid(lattice: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """The B-spline surface at every pixel centre, separably."""
    h, w = shape
    cy, cx = lattice.shape[0] - 3, lattice.shape[1] - 3
    ix, fx = _lattice_coords(np.arange(w) + 0.5, w, cx)
    iy, fy = _lattice_coords(np.arange(h) + 0.5, h, cy)
    bx, by = _bspline_basis(fx), _bspline_basis(fy)  # (w, 4), (h, 4)
    # Columns first: (cy + 3, w) = sum_k lattice[:, ix + k] * bx[:, k].
    along_x = sum(lattice[:, ix + k] * bx[None, :, k] for k in range(4))
    return sum(by[:, j, None] * along_x[iy + j, :] for j in range(4))


def mba(
    points: np.ndarray, values: np.ndarray, shape: tuple[int, int], finest_px: float = 2.0
) -> np.ndarray:
    """Multilevel B-spline approximation of scattered data on a pixel grid.

    Parameters
    ----------
    points
        ``(n, 2)`` positions ``(x, y)`` in px (pixel centres at ``k + 0.5``).
    values
        ``(n,)`` data values.
    shape
        ``(H, W)`` of the output grid.
    finest_px
        Spacing of the finest lattice; coarser levels halve the cell count each time
        down to a 1 × 1 lattice.

    Returns
    -------
    ``(H, W)`` float64 surface.

    References
    ----------
    S. Lee, G. Wolberg, S. Y. Shin, "Scattered data interpolation with multilevel
    B-splines", IEEE TVCG 3(3), 1997 (Algorithm 2, evaluated as a sum of levels).
    """
    points = np.asarray(points, np.float64)
    residual = np.asarray(values, np.float64).copy()
    h, w = shape
    n_levels = max(1, int(np.ceil(np.log2(max(h, w) / finest_px))) + 1)
    surface = np.zeros(shape)
    for level in range(n_levels):
        k = 2**level
        cells = (max(1, round(k * h / max(h, w))), max(1, round(k * w / max(h, w))))
        lattice = _ba_level(points, residual, shape, cells)
        residual -= _evaluate_points(lattice, points, shape)
        surface += _evaluate_grid(lattice, shape)
    return surface


def rib_samples(
    samples: np.ndarray, left: np.ndarray, right: np.ndarray, per_rib: int = 8
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Scattered (point, u, v) data along every rib: the uv known by construction (§3.5.1)."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(samples, axis=0), axis=1))])
    u = s / max(s[-1], 1e-9)
    t = np.linspace(0.0, 1.0, per_rib + 1)
    pts, us, vs = [], [], []
    for end, sign in ((left, -1.0), (right, 1.0)):
        p = samples[:, None, :] + t[None, :, None] * (end - samples)[:, None, :]
        pts.append(p.reshape(-1, 2))
        us.append(np.repeat(u, len(t)))
        vs.append(np.tile(sign * t, len(samples)))
    return np.concatenate(pts), np.concatenate(us), np.concatenate(vs)


def uv_from_ribs(
    samples: np.ndarray,
    left: np.ndarray,
    right: np.ndarray,
    region: np.ndarray,
    finest_px: float = 2.0,
) -> np.ndarray:
    """u and v at every pixel of ``region`` (NaN elsewhere), by :func:`mba` over the ribs.

    Returns
    -------
    ``(H, W, 2)`` float32: u clipped to [0, 1], v to [-1, 1].
    """
    pts, u, v = rib_samples(samples, left, right)
    shape = region.shape
    # Pixel centres are at k + 0.5 in the MBA domain; rib points are in pixel-index coords.
    pts = pts + 0.5
    uv = np.stack(
        [
            np.clip(mba(pts, u, shape, finest_px), 0, 1),
            np.clip(mba(pts, v, shape, finest_px), -1, 1),
        ],
        axis=-1,
    )
    uv[~region] = np.nan
    return uv.astype(np.float32)
