"""Find the capture sheet in a photo: ArUco markers → layout → homography (docs/architecture.md §2).

Markers are detected on a half-resolution 8-bit rendition (fast) and their corners refined
to sub-pixel accuracy on the full-resolution image. The marker ids say which sheet this is;
the homography from sheet mm to capture pixels is fitted robustly (MAGSAC) and then by
least squares on the inliers.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from pipeline.capture.sheet import (
    ARUCO_DICTIONARY,
    MARKERS_PER_SHEET,
    N_LAYOUT_CODES,
    SheetLayout,
    layout_from_marker_id,
    sheet_layout,
)
from pipeline.errors import FiducialError
from pipeline.geometry import apply_homography

MIN_MARKERS = 3
"""Fewest markers that pin the sheet down (three spread markers, twelve corners)."""


@dataclass(frozen=True)
class SheetDetection:
    """A located sheet."""

    sheet: SheetLayout
    marker_ids: tuple[int, ...]
    corners_capture_px: np.ndarray
    H_mm_to_capture: np.ndarray
    reprojection_rms_px: float

    def to_json(self) -> dict:
        return {
            "paper": self.sheet.paper,
            "layout": self.sheet.layout,
            "marker_ids": list(self.marker_ids),
            "homography_mm_to_capture": np.round(self.H_mm_to_capture, 12).tolist(),
            "reprojection_rms_px": round(self.reprojection_rms_px, 6),
        }


def detection_image(rgb_linear: np.ndarray) -> np.ndarray:
    """8-bit, gamma-encoded grey image of a linear capture for marker detection.

    In place on one float32 grey plane (a 6 MP frame in 0.03 s; numpy's channel mean and
    chained temporaries took 0.18 s).
    """
    grey = cv2.transform(np.asarray(rgb_linear, np.float32), np.full((1, 3), 1 / 3, np.float32))
    top = float(np.percentile(grey[::4, ::4], 99.5))
    grey *= 1.0 / top if top > 0 else 1.0
    np.clip(grey, 0.0, 1.0, out=grey)
    np.sqrt(grey, out=grey)
    grey *= 255.0
    return np.rint(grey, out=grey).astype(np.uint8)


def detect_markers(grey8: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Detect DICT_4X4_50 markers; return ids ``(N,)`` and corners ``(N, 4, 2)`` in px.

    Detection runs at half resolution when the image is large; corners are then refined
    with :func:`cv2.cornerSubPix` at full resolution.
    """
    scale = 0.5 if max(grey8.shape) > 2000 else 1.0
    small = (
        grey8
        if scale == 1.0
        else cv2.resize(grey8, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    )
    detector = cv2.aruco.ArucoDetector(
        cv2.aruco.getPredefinedDictionary(ARUCO_DICTIONARY), cv2.aruco.DetectorParameters()
    )
    corners, ids, _ = detector.detectMarkers(small)
    if ids is None or len(ids) == 0:
        return np.zeros(0, int), np.zeros((0, 4, 2))
    ids = np.asarray(ids).reshape(-1)  # OpenCV 5 returns (N,), OpenCV 4 (N, 1)
    pts = (np.concatenate([c.reshape(4, 2) for c in corners]) + 0.5) / scale - 0.5
    side = (
        np.median([np.linalg.norm(c.reshape(4, 2)[0] - c.reshape(4, 2)[1]) for c in corners])
        / scale
    )
    win = int(np.clip(side / 12, 2, 10))
    refined = cv2.cornerSubPix(
        grey8,
        pts.astype(np.float32).reshape(-1, 1, 2),
        (win, win),
        (-1, -1),
        (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 40, 0.005),
    )
    order = np.argsort(ids, kind="stable")
    return ids[order], refined.reshape(-1, 4, 2)[order].astype(np.float64)


def locate_sheet(path: Path, grey8: np.ndarray) -> SheetDetection | None:
    """Locate the capture sheet, or return None when no marker at all is visible.

    Raises
    ------
    FiducialError
        Markers are visible but too few to rectify, or they belong to different sheets.
    """
    ids, corners = detect_markers(grey8)
    ours = ids < MARKERS_PER_SHEET * N_LAYOUT_CODES  # ignore stray markers of other sheets
    ids, corners = ids[ours], corners[ours]
    if len(ids) == 0:
        return None
    sheets = {layout_from_marker_id(int(mid)) for mid in ids}
    if len(sheets) > 1:
        raise FiducialError(
            path,
            f"markers of several sheets in one photo ({sorted(sheets)})",
            "photograph one capture sheet at a time",
        )
    paper, layout = sheets.pop()
    if len(ids) < MIN_MARKERS:
        raise FiducialError(
            path,
            f"only {len(ids)} of 6 sheet markers visible, too few to rectify",
            "photograph the whole sheet with all corner markers in frame "
            "(or pass --no-sheet for a capture without the sheet)",
        )
    sheet = sheet_layout(paper, layout)
    known = sheet.marker_corners_mm()
    mm = np.concatenate([known[int(mid)] for mid in ids])
    px = corners.reshape(-1, 2)
    _, inliers = cv2.findHomography(mm, px, cv2.USAC_MAGSAC, 3.0)
    keep = inliers.ravel().astype(bool) if inliers is not None else np.ones(len(mm), bool)
    H, _ = cv2.findHomography(mm[keep], px[keep], 0)
    if H is None:
        raise FiducialError(
            path,
            "sheet markers found but their geometry is inconsistent",
            "retake the photo with the sheet flat and all markers sharp",
        )
    residual = np.linalg.norm(apply_homography(H, mm[keep]) - px[keep], axis=1)
    return SheetDetection(
        sheet=sheet,
        marker_ids=tuple(int(i) for i in ids),
        corners_capture_px=corners,
        H_mm_to_capture=H / H[2, 2],
        reprojection_rms_px=float(np.sqrt(np.mean(residual**2))),
    )
