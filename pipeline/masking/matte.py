"""Paper-normalised lightness → alpha matte (coverage 0–1) and a binary stroke mask.

docs/architecture.md §3, dissertation §3.5.1: an exemplar is the grey-scale intensity of a stroke
on white paper. With paper luminance ``Y_paper`` and a fully covered pixel's darkening
``D_full``, a pixel that reads ``Y`` has darkening ``D = 1 - Y / Y_paper`` and, for an
opaque medium, coverage ``alpha = D / D_full`` (area mixing of paint and paper is linear in
luminance). A transparent glaze covers its footprint fully at any density, so its matte
saturates at a low quantile of the core's darkening instead of a high one.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy import ndimage

from pipeline.colorimetry.cielab import f_lab
from pipeline.morphology import fill_holes

MATTE_KINDS: dict[str, tuple[float, float]] = {"opaque": (0.8, 1.0), "glaze": (0.0, 0.2)}
"""Matte kind → quantile band of the stroke core's darkening whose median is full coverage.

Opaque media: the darkest fifth of the core is fully covered paint (its median is robust to
noise). A glaze: even its lightest fifth covers the paper fully."""


def darkening(Y: np.ndarray, Y_paper: np.ndarray) -> np.ndarray:
    """``D = clip(1 - Y / Y_paper, 0, 1)``: 0 on bare paper, 1 for a black that reflects nothing."""
    return np.clip(1.0 - Y / Y_paper, 0.0, 1.0).astype(np.float32)


def lightness_L(Y: np.ndarray, Y_paper: np.ndarray) -> np.ndarray:
    """CIE L* of the paper-relative luminance (paper = 100), the exemplar's grey-scale image."""
    return (116.0 * f_lab(np.clip(Y / Y_paper, 0.0, 1.0)) - 16.0).astype(np.float32)


def noise_floor(D: np.ndarray, paper: np.ndarray) -> float:
    """Three robust standard deviations of the darkening over bare paper (MAD estimate)."""
    values = D[paper]
    if values.size < 16:
        return 0.02
    mad = np.median(np.abs(values - np.median(values)))
    return float(np.clip(3.0 * 1.4826 * mad + np.median(values), 0.005, 0.15))


def full_cover_darkening(D: np.ndarray, core: np.ndarray, matte: str) -> float:
    """Darkening of a fully covered pixel, from the stroke core (see :data:`MATTE_KINDS`)."""
    values = D[core]
    if values.size == 0:
        values = D[D > 0]
    if values.size == 0:
        return 1.0
    lo, hi = np.quantile(values, MATTE_KINDS[matte])
    band = values[(values >= lo) & (values <= hi)]
    return float(max(np.median(band), 0.05))


def alpha_matte(D: np.ndarray, D_full: float, floor: float) -> np.ndarray:
    """Coverage ``clip((D - floor) / (D_full - floor), 0, 1)``; ``floor`` drops paper noise."""
    return np.clip((D - floor) / max(D_full - floor, 1e-3), 0.0, 1.0).astype(np.float32)


def stroke_mask(
    alpha: np.ndarray, threshold: float, closing_px: int, max_hole_px: int | None = None
) -> np.ndarray:
    """Binary stroke region: alpha above ``threshold``, bristle gaps closed, small holes filled.

    The closing radius bridges the paper showing between dry-brush streaks (§3.5.1 treats a
    stroke's outline as one region around all its marks); holes up to ``max_hole_px`` are
    filled (all when None), larger ones — the inside of a decorative curl — stay paper.
    """
    mask = (alpha >= threshold).astype(np.uint8)
    if closing_px > 0:
        disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * closing_px + 1,) * 2)
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, disk, borderType=cv2.BORDER_CONSTANT)
    mask = mask > 0
    filled = fill_holes(mask)
    if max_hole_px is None:
        return filled
    holes, n = ndimage.label(filled & ~mask)
    if n == 0:
        return mask
    sizes = np.bincount(holes.ravel())
    small = sizes <= max_hole_px
    small[0] = False
    return mask | small[holes]
