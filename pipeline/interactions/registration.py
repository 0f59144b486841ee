"""Before/after registration of a smudge sheet's two photos (dissertation §3.5.2).

SIFT features (OpenCV) matched with Lowe's ratio test and a homography by pycolmap's
LO-RANSAC; the residual (RMS over the inliers) and the inlier count are recorded. The
print (markers, cards, cell outlines) is most of the texture and the same on every sheet,
so the photos also have to agree on where the paint is in the cells (:func:`paint_agreement`)
to count as one sheet; a failure says how many matches agreed and how well the paint did.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import pycolmap

from pipeline.capture.sheet import mm_to_px_matrix, rect_to_px_slices, render_ink, sheet_layout
from pipeline.errors import ContentError
from pipeline.geometry import apply_homography

MIN_INLIERS = 60
MIN_PAINT_IOU = 0.6
"""Before and after must agree this well on where the paint is (a smudge moves little)."""
RATIO = 0.75
MAX_ERROR_PX = 1.5
MASK_PX_PER_MM = 2.0


class RegistrationError(ContentError):
    """Two photos that cannot be registered (different sheets, too little texture)."""


@dataclass(frozen=True)
class Registration:
    """``H`` maps the first photo's px to the second's."""

    H: np.ndarray
    matches: int
    inliers: int
    inlier_rms_px: float

    def to_json(self) -> dict:
        return {
            "H": np.round(self.H, 12).tolist(),
            "matches": self.matches,
            "inliers": self.inliers,
            "inlier_rms_px": round(self.inlier_rms_px, 6),
        }


def cells_mask(meta: dict, mm_to_image: np.ndarray, shape: tuple[int, int], inset_mm: float = 3.0):
    """Where an image shows the sheet's cells away from any printed ink (the image's px).

    ``meta`` is the decode's JSON (paper and layout); ``mm_to_image`` maps sheet mm into
    the image: the decode's homography for the photo, ``mm_to_px_matrix`` for a rectified
    decode.
    """
    sheet = sheet_layout(meta["sheet"]["paper"], meta["sheet"]["layout"])
    ink = render_ink(sheet, MASK_PX_PER_MM) > 0.02
    ink = cv2.dilate(ink.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    cells = np.zeros(ink.shape, bool)
    for cell in sheet.cells:
        cells[rect_to_px_slices(cell, MASK_PX_PER_MM, inset_mm)] = True
    raster = (cells & ~ink).astype(np.uint8)
    H = np.asarray(mm_to_image, np.float64) @ np.linalg.inv(mm_to_px_matrix(MASK_PX_PER_MM))
    return cv2.warpPerspective(raster, H, (shape[1], shape[0]), flags=cv2.INTER_NEAREST) > 0


def grey8(rgb_linear: np.ndarray) -> np.ndarray:
    """8-bit perceptual grey, normalised per image (the photos differ in exposure)."""
    grey = rgb_linear.mean(axis=2)
    top = float(np.percentile(grey, 99.5))
    return np.round(np.sqrt(np.clip(grey / max(top, 1e-9), 0, 1)) * 255).astype(np.uint8)


def matched_points(first: np.ndarray, second: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """SIFT matches between two 8-bit grey photos passing Lowe's ratio test, ``(n, 2)`` each.

    Raises
    ------
    RegistrationError
        Too few features or matches.
    """
    sift = cv2.SIFT_create(nfeatures=8000)
    k1, d1 = sift.detectAndCompute(first, None)
    k2, d2 = sift.detectAndCompute(second, None)
    if d1 is None or d2 is None or len(k1) < 8 or len(k2) < 8:
        raise RegistrationError(f"too few features ({len(k1)} and {len(k2)}) in the photos")
    pairs = cv2.BFMatcher(cv2.NORM_L2).knnMatch(d1, d2, k=2)
    good = [m for m, n in (p for p in pairs if len(p) == 2) if m.distance < RATIO * n.distance]
    if len(good) < 8:
        raise RegistrationError(f"only {len(good)} feature matches between the photos")
    p1 = np.array([k1[m.queryIdx].pt for m in good], np.float64)
    p2 = np.array([k2[m.trainIdx].pt for m in good], np.float64)
    return p1, p2


def register(first: np.ndarray, second: np.ndarray) -> Registration:
    """Homography from ``first`` to ``second`` (8-bit grey photos): pycolmap LO-RANSAC.

    Raises
    ------
    RegistrationError
        Too few features or matches, or too few matches agreeing on one homography.
    """
    return estimate_homography(*matched_points(first, second))


def estimate_homography(p1: np.ndarray, p2: np.ndarray) -> Registration:
    """pycolmap LO-RANSAC homography mapping matched points ``p1`` to ``p2``.

    Raises
    ------
    RegistrationError
        Too few matches agreeing on one homography.
    """
    pycolmap.logging.minloglevel = 2
    options = pycolmap.RANSACOptions(max_error=MAX_ERROR_PX)
    found = pycolmap.estimate_homography_matrix(p1, p2, options)
    inliers = 0 if found is None else int(found["num_inliers"])
    if found is None or inliers < MIN_INLIERS:
        raise RegistrationError(
            f"only {inliers} of {len(p1)} feature matches agree on one homography "
            f"(need {MIN_INLIERS})"
        )
    H = np.asarray(found["H"], np.float64)
    mask = np.asarray(found["inlier_mask"], bool)
    residual = np.linalg.norm(apply_homography(H, p1[mask]) - p2[mask], axis=1)
    return Registration(H / H[2, 2], len(p1), inliers, float(np.sqrt(np.mean(residual**2))))


def paint_agreement(before: np.ndarray, after: np.ndarray, cells: np.ndarray) -> float:
    """IoU of the painted pixels (darker than the paper) of two aligned photos' cells.

    A smudge moves a little paint; another sheet's strokes lie elsewhere.
    """

    def painted(grey: np.ndarray) -> np.ndarray:
        paper = float(np.median(grey[cells]))
        return cells & (grey < 0.75 * paper)

    a, b = painted(before), painted(after)
    return float((a & b).sum() / max((a | b).sum(), 1))
