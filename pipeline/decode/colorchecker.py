"""Find a ColorChecker (classic 24) in a capture without the sheet, and sample its patches.

OpenCV's ``mcc`` detector finds the chart on an 8-bit rendition; the 24 patch centres
follow from the chart's corner quad (6 × 4 grid), and the *linear* image is sampled
there, over the central 40 % of each patch (docs/architecture.md §2).
"""

from __future__ import annotations

import cv2
import numpy as np

from pipeline.geometry import apply_homography


def find_colorchecker(rgb_linear: np.ndarray) -> np.ndarray | None:
    """Corner quad ``(4, 2)`` of a ColorChecker 24 (patch 1's corner first), or None."""
    grey_top = float(np.percentile(rgb_linear[::4, ::4], 99.5))
    encoded = np.sqrt(np.clip(rgb_linear / max(grey_top, 1e-9), 0, 1))
    bgr8 = np.round(encoded[..., ::-1] * 255).astype(np.uint8)
    detector = cv2.mcc.CCheckerDetector_create()
    detector.setColorChartType(cv2.mcc.MCC24)
    if not detector.process(bgr8, 1):
        return None
    return np.asarray(detector.getBestColorChecker().getBox(), dtype=np.float64)


def sample_colorchecker(rgb_linear: np.ndarray, box: np.ndarray) -> np.ndarray:
    """Mean linear RGB ``(24, 3)`` of the chart's patches in chart order."""
    unit = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=np.float64)
    H = cv2.getPerspectiveTransform(unit.astype(np.float32), box.astype(np.float32))
    means = np.empty((24, 3))
    offsets = np.linspace(-0.2, 0.2, 21)
    du, dv = np.meshgrid(offsets / 6, offsets / 4)
    for k in range(24):
        col, row = k % 6, k // 6
        grid = np.stack([(col + 0.5) / 6 + du.ravel(), (row + 0.5) / 4 + dv.ravel()], axis=1)
        centre_px = apply_homography(H, grid)
        ix = np.clip(np.round(centre_px[:, 0]).astype(int), 0, rgb_linear.shape[1] - 1)
        iy = np.clip(np.round(centre_px[:, 1]).astype(int), 0, rgb_linear.shape[0] - 1)
        means[k] = np.median(rgb_linear[iy, ix], axis=0)
    return means
