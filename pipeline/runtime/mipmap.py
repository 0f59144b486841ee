"""Exemplar images prefiltered for the rate at which a stroke samples them (mip-mapping).

The warp (§3.6.2) reads an exemplar at one point per query pixel. Where a query pixel
spans several exemplar pixels (a stroke thinner than the exemplars, a pressure taper's
narrow end) point sampling skips most of the grain and folds what it skips into speckle
and a jagged outline (aliasing); the dissertation's warp is silent on it, as on any
resampling filter. Level ``k`` of an image is low-passed for a rate of ``2**k`` exemplar px
per query px and kept on that coarser grid; between two levels their samples are blended
(Williams 1983, "Pyramidal parametrics"). A pixel reads the level of its footprint's short
axis, ``log2`` of that rate over :data:`UNFILTERED_RATE` (up to it only level 0, the
exemplar itself), and averages several reads along a long axis (:class:`Footprint`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter, map_coordinates, spline_filter

SPLINE_ORDER = 3
"""Every level is sampled by cubic B-splines (§3.6.2's warp)."""
LEVELS = 4
"""Levels 0–3; beyond level 3's rate it is read as it is (a stroke a tenth of the
exemplars' thickness)."""
MAX_TAPS = 8
"""Most reads averaged along a footprint's long axis (:class:`Footprint`)."""
UNFILTERED_RATE = np.sqrt(2.0)
"""The rate up to which level 0 is read unfiltered. A cubic B-spline read √2 px apart
folds back only the band above 0.35 cycles per px, where a photographed or scanned
exemplar holds little (its optics have blurred it); filtering there would soften the
grain of every stroke a little thinner than the exemplars (a 0.8 × query's real scan
lost 4 % of its high-frequency energy mid-stroke)."""


def level_image(image: np.ndarray, k: int) -> np.ndarray:
    """B-spline coefficients of ``image`` at level ``k``: low-passed by a Gaussian of σ =
    ½ √(4ᵏ − 1) px and subsampled every ``2**k`` px (level 0: the image itself).

    σ is what a pyramid of one-pixel Gaussians halving at every level accumulates; level
    ``k``'s pixel ``j`` lies at the image's pixel ``j · 2**k``.

    One-pixel stripes, the finest grain there is, read at level 0 and at level 1:

    >>> image = np.tile(np.array([0.0, 1.0], np.float32), (16, 8))
    >>> rows, cols = np.full(4, 8.0), np.arange(4.0, 8.0)
    >>> read = lambda at: _blended(lambda k: level_image(image, k), rows, cols, at)
    >>> (read(np.zeros(4)).round(2) + 0.0).tolist(), read(np.ones(4)).round(2).tolist()
    ([0.0, 1.0, 0.0, 1.0], [0.48, 0.47, 0.48, 0.48])
    """
    if k == 0:
        return spline_filter(image, SPLINE_ORDER, np.float32, "nearest")
    low = gaussian_filter(
        np.asarray(image, np.float32), 0.5 * np.sqrt(4.0**k - 1.0), mode="nearest"
    )
    step = 2**k
    return spline_filter(low[::step, ::step], SPLINE_ORDER, np.float32, "nearest")


def level_of_rate(rate: np.ndarray) -> np.ndarray:
    """The level (fractional) at which to read an image sampled ``rate`` px per pixel.

    >>> level_of_rate(np.array([0.8, 1.4, 2.0, 4.0, 100.0])).round(2).tolist()
    [0.0, 0.0, 0.5, 1.5, 3.0]
    """
    return np.clip(np.log2(np.maximum(rate / UNFILTERED_RATE, 1.0)), 0.0, LEVELS - 1.0)


@dataclass(frozen=True)
class Footprint:
    """Where each query pixel reads an image: at the level for its footprint's short axis
    (``level``; None: level 0 everywhere), and, for the pixels ``tapped``, ``taps`` reads
    spread evenly over the long axis ``axis`` (``(n, 2)`` x, y: the axis's whole extent in
    level-0 px), averaged.

    A stroke's pressure taper narrows it across, not along, and the exemplar is read four
    px across per px where it is a quarter as thick; a level filtered for four would blur
    it along as well, one read at level 0 aliases it across (its bristle streaks broken
    into beads). A GPU's anisotropic filtering does the same.
    """

    level: np.ndarray | None
    tapped: np.ndarray
    taps: np.ndarray
    axis: np.ndarray


def taps(short: np.ndarray, long: np.ndarray) -> np.ndarray:
    """Reads along a footprint's long axis of ``long`` level-0 px whose short axis spans
    ``short``: one per :data:`UNFILTERED_RATE` × the short axis (at least one px).

    >>> taps(np.array([1.0, 1.0, 4.0, 0.5]), np.array([1.2, 3.3, 4.0, 3.3])).tolist()
    [1, 3, 1, 3]
    """
    reach = UNFILTERED_RATE * np.maximum(short, 1.0)
    return np.clip(np.ceil(long / reach), 1, MAX_TAPS).astype(np.int64)


def sample(level: Callable[[int], np.ndarray], rows, cols, where: Footprint | None) -> np.ndarray:
    """An image read at (``rows``, ``cols``) of level 0's grid over each point's
    footprint (None: one read at level 0). ``level(k)`` gives level ``k``'s coefficients
    (:func:`level_image`)."""
    if where is None:
        return _read(level(0), rows, cols, 0)
    out = _at(level, rows, cols, where.level)
    for n in np.unique(where.taps):
        group = where.taps == n
        sel, axis = where.tapped[group], where.axis[group]
        at = None if where.level is None else where.level[sel]
        total = np.zeros(len(sel))
        for j in range(n):
            offset = (j + 0.5) / n - 0.5
            total += _at(
                level, rows[sel] + offset * axis[:, 1], cols[sel] + offset * axis[:, 0], at
            )
        out[sel] = total / n
    return out


def _at(level: Callable[[int], np.ndarray], rows, cols, at: np.ndarray | None) -> np.ndarray:
    """Each point read at its level ``at`` (None: all at level 0)."""
    return _read(level(0), rows, cols, 0) if at is None else _blended(level, rows, cols, at)


def _blended(level: Callable[[int], np.ndarray], rows, cols, at: np.ndarray) -> np.ndarray:
    """Each point read at its level ``at``: the two levels either side blended linearly."""
    out = np.empty(len(at))
    below = np.floor(at).astype(np.int64)
    for k in np.unique(below):
        here = np.flatnonzero(below == k)
        out[here] = _read(level(int(k)), rows[here], cols[here], k)
        up = here[at[here] > k]
        if len(up):
            t = at[up] - k
            out[up] = (1.0 - t) * out[up] + t * _read(level(int(k) + 1), rows[up], cols[up], k + 1)
    return out


def _read(coefficients: np.ndarray, rows, cols, k: int) -> np.ndarray:
    scale = 1.0 / 2**k
    return map_coordinates(
        coefficients,
        [rows * scale, cols * scale],
        order=SPLINE_ORDER,
        mode="nearest",
        prefilter=False,
    )
