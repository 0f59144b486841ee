"""Per-pixel precomputation of an exemplar (dissertation §4.4.1 and §4.4.3).

- :func:`signed_distance`: the signed distance field of the exemplar binarised at alpha 0.5
  (negative inside, px; the outline placed sub-pixel from the matte), optional per
  library (§4.4.1: it preserves lines in some exemplars and joins unrelated ones in others);
- :func:`gaussian_pyramid`: three Gaussian pyramid levels (§4.4.3);
- :func:`orientation_field`: per-pixel stroke orientation interpolated from the spine
  directions and the perpendiculars of the ribs (§4.4.3);
- :func:`oriented_neighbourhoods`: the 5 × 5 neighbourhood of every stroke pixel, upright
  along that orientation (§4.4.3).
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree
from skimage import measure

from pipeline.vectorize.uv import mba


def signed_distance(coverage: np.ndarray, level: float = 0.5) -> np.ndarray:
    """Signed distance (px) from each pixel centre to the exemplar's outline, negative inside.

    The outline is the ``level`` iso-line of the coverage found by marching squares
    (``skimage.measure.find_contours``), so an anti-aliased matte places it to a fraction
    of a pixel; a plain boolean mask puts it half-way between inside and outside pixels.
    Distances are to that polyline (densified every 0.2 px), through a k-d tree.
    """
    coverage = np.asarray(coverage, np.float64)
    padded = np.pad(coverage, 1)
    points = []
    for contour in measure.find_contours(padded, level):
        steps = np.diff(contour, axis=0)
        counts = np.maximum(np.ceil(np.linalg.norm(steps, axis=1) / 0.2).astype(int), 1)
        for start, step, count in zip(contour[:-1], steps, counts, strict=True):
            points.append(start + np.outer(np.arange(count) / count, step))
    h, w = coverage.shape
    if not points:
        return np.full((h, w), np.inf if coverage.max() < level else -np.inf, np.float32)
    # Big leaves, split at the midpoint: on these dense curves a query visits far fewer
    # nodes (2.3-2.9x faster on the sample's decorative exemplars, the same distances).
    tree = cKDTree(
        np.concatenate(points) - 1.0, leafsize=64, compact_nodes=False, balanced_tree=False
    )
    rows, cols = np.mgrid[0:h, 0:w]
    distance, _ = tree.query(np.stack([rows.ravel(), cols.ravel()], axis=1))
    inside = coverage >= level
    return np.where(inside, -1.0, 1.0) * distance.reshape(h, w).astype(np.float32)


def gaussian_pyramid(image: np.ndarray, levels: int = 3) -> list[np.ndarray]:
    """``levels`` Gaussian pyramid levels, level 0 the image, each next one half the size."""
    pyramid = [np.asarray(image, np.float32)]
    for _ in range(levels - 1):
        pyramid.append(cv2.pyrDown(pyramid[-1], borderType=cv2.BORDER_REPLICATE))
    return pyramid


def _unit(vectors: np.ndarray) -> np.ndarray:
    return vectors / np.maximum(np.linalg.norm(vectors, axis=-1, keepdims=True), 1e-12)


def orientation_field(
    samples: np.ndarray, left: np.ndarray, right: np.ndarray, shape: tuple[int, int]
) -> np.ndarray:
    """Unit stroke orientation ``(H, W, 2)`` from the spine and the ribs (§4.4.3).

    At the spine the orientation is ``x_i - x_{i-1}`` (central differences here); at the
    outline it is the rib direction turned by 90° towards the stroke direction; both
    components are interpolated with :func:`pipeline.vectorize.uv.mba` and renormalised.
    """
    tangent = _unit(np.gradient(samples, axis=0))
    # Left rib l - x points along (ty, -tx); turning it by +90° gives (tx, ty) again.
    along_left = _unit(np.stack([-(left - samples)[:, 1], (left - samples)[:, 0]], axis=1))
    along_right = _unit(np.stack([(right - samples)[:, 1], -(right - samples)[:, 0]], axis=1))
    # Ribs that collapsed onto the spine have no direction of their own.
    along_left = np.where(np.linalg.norm(left - samples, axis=1)[:, None] > 1, along_left, tangent)
    along_right = np.where(
        np.linalg.norm(right - samples, axis=1)[:, None] > 1, along_right, tangent
    )
    points = np.concatenate([samples, left, right]) + 0.5
    values = np.concatenate([tangent, along_left, along_right])
    field = np.stack([mba(points, values[:, k], shape) for k in range(2)], axis=-1)
    return _unit(field).astype(np.float32)


def oriented_neighbourhoods(
    image: np.ndarray, orientation: np.ndarray, pixels: np.ndarray, radius: int = 2
) -> np.ndarray:
    """The ``(2 radius + 1)²`` neighbourhood of each pixel, sampled upright along its orientation.

    Parameters
    ----------
    image
        ``(H, W)`` level image.
    orientation
        ``(H, W, 2)`` unit orientation at that level (the neighbourhood's "up").
    pixels
        ``(N, 2)`` integer ``(x, y)`` pixels.

    Returns
    -------
    ``(N, (2 radius + 1)²)`` float32, row-major over (along, across) offsets, bilinear.
    """
    x, y = pixels[:, 0].astype(np.float64), pixels[:, 1].astype(np.float64)
    up = orientation[pixels[:, 1], pixels[:, 0]].astype(np.float64)
    side = np.stack([-up[:, 1], up[:, 0]], axis=1)
    offsets = np.arange(-radius, radius + 1, dtype=np.float64)
    a, b = np.meshgrid(offsets, offsets, indexing="ij")  # a along "up", b across
    sx = x[:, None] + a.ravel()[None] * up[:, :1] + b.ravel()[None] * side[:, :1]
    sy = y[:, None] + a.ravel()[None] * up[:, 1:] + b.ravel()[None] * side[:, 1:]
    values = ndimage.map_coordinates(image, [sy.ravel(), sx.ravel()], order=1, mode="nearest")
    return values.reshape(len(pixels), -1).astype(np.float32)
