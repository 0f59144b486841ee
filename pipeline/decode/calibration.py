"""Photometric calibration of a decoded capture: flat field, white balance, colour correction.

Pure functions on arrays (docs/architecture.md §2):

- :func:`patch_mean`: robust mean of a sheet patch in the rectified image;
- :func:`flat_field`: smooth illumination/vignetting field fitted on blank paper, so
  uneven light does not leak into colours or mattes;
- :func:`white_balance_gains`: per-channel gains that make a neutral of known reflectance
  read that reflectance in every channel (white balance and exposure in one);
- :func:`colorchecker_present`: whether the optional ColorChecker zone holds a chart;
- :func:`dng_matrix_correction`: the camera matrix path (DNG ColorMatrix + Bradford
  adaptation to D65) when no chart is visible;
- :func:`apply_to_image`: white-balanced camera RGB → linear Rec.709 (D65), one compiled
  pass over the pixels.
"""

from __future__ import annotations

import numba
import numpy as np

from pipeline.capture.sheet import Rect, SheetLayout, rect_to_px_slices
from pipeline.colorimetry.colour_science import colour
from pipeline.colorimetry.correction import ColourCorrection

XYZ_TO_REC709 = np.asarray(colour.RGB_COLOURSPACES["sRGB"].matrix_XYZ_to_RGB)
REC709_TO_XYZ = np.linalg.inv(XYZ_TO_REC709)


def patch_mean(
    image: np.ndarray, rect_mm: Rect, px_per_mm: float, inset_mm: float = 1.5
) -> np.ndarray:
    """Trimmed mean (10–90 % per channel) of the pixels inside a patch, away from its border.

    Returns NaN per channel when the patch lies outside the image.
    """
    rows, cols = rect_to_px_slices(rect_mm, px_per_mm, inset_mm)
    values = image[rows, cols].reshape(-1, image.shape[2])
    if len(values) == 0:
        return np.full(image.shape[2], np.nan)
    lo, hi = np.percentile(values, [10, 90], axis=0)
    inside = (values >= lo) & (values <= hi)
    return np.nansum(np.where(inside, values, 0.0), axis=0) / np.maximum(inside.sum(axis=0), 1)


def _poly2_terms(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.stack([np.ones_like(x), x, y, x * x, x * y, y * y], axis=-1)


def flat_field(image: np.ndarray, sheet: SheetLayout, px_per_mm: float) -> np.ndarray:
    """Relative illumination over the rectified sheet, 1 at the white patch centre.

    A quadratic in sheet mm is fitted to the log luminance of the blank-paper samples
    (:attr:`SheetLayout.paper_samples`); samples off the image are skipped.

    Returns
    -------
    ``(H, W)`` float32 field to divide the image by.
    """
    centres, logs = [], []
    for rect in sheet.paper_samples:
        value = patch_mean(image, rect, px_per_mm, inset_mm=0.5).mean()
        if np.isfinite(value) and value > 0:
            centres.append(((rect[0] + rect[2]) / 2, (rect[1] + rect[3]) / 2))
            logs.append(np.log(value))
    h, w = image.shape[:2]
    if len(logs) < 12:
        return np.ones((h, w), np.float32)
    c = np.asarray(centres) / np.array([sheet.width_mm, sheet.height_mm])
    coef, *_ = np.linalg.lstsq(_poly2_terms(c[:, 0], c[:, 1]), np.asarray(logs), rcond=None)
    wx0, wy0, wx1, wy1 = sheet.white_patch
    ref = (
        _poly2_terms(
            np.array((wx0 + wx1) / 2 / sheet.width_mm), np.array((wy0 + wy1) / 2 / sheet.height_mm)
        )
        @ coef
    )
    x = ((np.arange(w) + 0.5) / px_per_mm / sheet.width_mm).astype(np.float32)
    y = ((np.arange(h) + 0.5) / px_per_mm / sheet.height_mm).astype(np.float32)
    # The quadratic separates into outer sums of 1-D terms: no (H, W, 6) temporary.
    k = (coef - np.eye(6)[0] * ref).astype(np.float32)
    field = (
        k[0]
        + k[1] * x[None, :]
        + k[2] * y[:, None]
        + k[3] * (x * x)[None, :]
        + k[4] * y[:, None] * x[None, :]
        + k[5] * (y * y)[:, None]
    )
    return np.exp(field)


def white_balance_gains(neutral_rgb: np.ndarray, reflectance: float) -> np.ndarray:
    """Gains that make a neutral patch of known reflectance read that value in every channel."""
    return reflectance / np.asarray(neutral_rgb, dtype=np.float64)


def colorchecker_present(patch_rgb: np.ndarray) -> bool:
    """Whether the 24 patches sampled from the ColorChecker zone look like a chart.

    A chart has a white-to-black range over 10× in its bottom row and strongly varying
    chromaticity; empty paper has neither.
    """
    patch_rgb = np.asarray(patch_rgb)
    if patch_rgb.shape != (24, 3) or not np.all(np.isfinite(patch_rgb)):
        return False
    grey = patch_rgb.mean(axis=1)
    chroma = patch_rgb / np.maximum(patch_rgb.sum(axis=1, keepdims=True), 1e-9)
    return bool(grey[18] > 10 * max(grey[23], 1e-9) and chroma[:18].std(axis=0).max() > 0.03)


def dng_matrix_correction(xyz_to_camera: np.ndarray, gains: np.ndarray) -> ColourCorrection:
    """Camera-matrix colour correction for white-balanced camera RGB (DNG path).

    camera RGB → XYZ through the inverse ColorMatrix, then Bradford adaptation from the
    scene white (the neutral the gains were measured on) to D65, scaled so that the
    balanced neutral (1, 1, 1) has Y = 1.
    """
    camera_to_xyz = np.linalg.inv(xyz_to_camera) @ np.diag(1.0 / np.asarray(gains))
    scene_white = camera_to_xyz @ np.ones(3)
    d65 = np.array([0.95047, 1.0, 1.08883])
    cat = colour.adaptation.matrix_chromatic_adaptation_VonKries(
        scene_white / scene_white[1], d65, transform="Bradford"
    )
    total = cat @ camera_to_xyz
    total /= (total @ np.ones(3))[1]
    return ColourCorrection(method="linear_3x3", matrix=total.T)


@numba.njit(cache=True)
def _correct_pixels(rgb: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """``expand(rgb) @ matrix`` per pixel, for a 3-row (3×3) or 6-row (root-polynomial)
    matrix; the terms are those of :mod:`pipeline.colorimetry.correction`, in its order."""
    h, w, _ = rgb.shape
    out = np.empty((h, w, 3), np.float32)
    root = matrix.shape[0] == 6
    zero = np.float32(0.0)
    for y in range(h):
        for x in range(w):
            r, g, b = rgb[y, x, 0], rgb[y, x, 1], rgb[y, x, 2]
            if root:
                rp, gp, bp = max(r, zero), max(g, zero), max(b, zero)
                rg, gb, rb = np.sqrt(rp * gp), np.sqrt(gp * bp), np.sqrt(rp * bp)
            for k in range(3):
                acc = r * matrix[0, k] + g * matrix[1, k] + b * matrix[2, k]
                if root:
                    acc += rg * matrix[3, k] + gb * matrix[4, k] + rb * matrix[5, k]
                out[y, x, k] = acc
    return out


def apply_to_image(correction: ColourCorrection, rgb: np.ndarray) -> np.ndarray:
    """Linear Rec.709 (D65) float32 of a white-balanced camera image under a correction.

    One compiled pass: no ``(H, W, terms)`` expansion is ever held (it took 0.24 s of a
    6 MP decode in numpy row chunks; the pass takes a tenth of that).
    """
    matrix = (correction.matrix @ XYZ_TO_REC709.T).astype(np.float32)
    return _correct_pixels(np.ascontiguousarray(rgb, dtype=np.float32), matrix)
