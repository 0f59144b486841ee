"""The printable capture sheet: markers at exact mm positions, layout ids, true paper size."""

from __future__ import annotations

import re

import cv2
import numpy as np
import pytest

from pipeline.capture.sheet import (
    ARUCO_DICTIONARY,
    LAYOUTS,
    PAPERS_MM,
    layout_from_marker_id,
    mm_to_px,
    sheet_layout,
)
from pipeline.image_io import read_image
from tests.conftest import run_pipeline


@pytest.mark.parametrize(("paper", "layout"), [("a4", "shapes"), ("letter", "pairs")])
def test_sheet_command_writes_exact_pdf_and_png(tmp_path, paper, layout):
    result = run_pipeline("sheet", "--paper", paper, "--layout", layout, "--out", tmp_path)
    assert result.returncode == 0, result.stderr
    pdf = (tmp_path / f"sheet_{paper}_{layout}.pdf").read_bytes()
    box = re.search(rb"/MediaBox \[\s*([\d.]+) ([\d.]+) ([\d.]+) ([\d.]+)\s*\]", pdf)
    width_pt, height_pt = float(box.group(3)), float(box.group(4))
    w_mm, h_mm = PAPERS_MM[paper]
    assert abs(width_pt - w_mm / 25.4 * 72) < 0.5 and abs(height_pt - h_mm / 25.4 * 72) < 0.5

    png, _ = read_image(tmp_path / f"sheet_{paper}_{layout}.png")
    ppm = 300 / 25.4
    assert abs(png.shape[1] - w_mm * ppm) <= 1 and abs(png.shape[0] - h_mm * ppm) <= 1
    grey = np.round(png[..., 0] * 255).astype(np.uint8)
    detector = cv2.aruco.ArucoDetector(
        cv2.aruco.getPredefinedDictionary(ARUCO_DICTIONARY), cv2.aruco.DetectorParameters()
    )
    corners, ids, _ = detector.detectMarkers(grey)
    sheet = sheet_layout(paper, layout)
    ids = np.asarray(ids).reshape(-1)
    assert sorted(ids) == sorted(sheet.markers)
    known = sheet.marker_corners_mm()
    for c, mid in zip(corners, ids, strict=True):
        assert layout_from_marker_id(int(mid)) == (paper, layout)
        error = np.abs(c.reshape(4, 2) - mm_to_px(known[int(mid)], ppm))
        assert error.max() < 1.0  # well under 0.1 mm at 300 dpi


def test_every_layout_has_distinct_marker_ids():
    ids = [set(sheet_layout(p, lay).markers) for p in PAPERS_MM for lay in LAYOUTS]
    assert all(len(a & b) == 0 for i, a in enumerate(ids) for b in ids[i + 1 :])
    assert all(max(s) < 50 for s in ids)


def test_sheet_has_references_ruler_and_cells():
    sheet = sheet_layout("a4", "shapes")
    assert len(sheet.markers) >= 4 and len(sheet.cells) == 16
    assert sheet.ruler[2] - sheet.ruler[0] == pytest.approx(100.0)
    assert len(sheet.colorchecker_patches) == 24 and len(sheet.neutral_ramp) == 6
    # Nothing printed overlaps: patches, cells and markers are pairwise disjoint.
    rects = [
        sheet.white_patch,
        sheet.grey_patch,
        *sheet.neutral_ramp,
        *sheet.swatches,
        sheet.colorchecker_zone,
        *sheet.markers.values(),
        *sheet.paper_samples,
    ]
    for i, a in enumerate(rects):
        for b in rects[i + 1 :]:
            assert a[2] <= b[0] or b[2] <= a[0] or a[3] <= b[1] or b[3] <= a[1], (a, b)


def test_the_marker_dictionary_is_opencvs_4x4_50():
    """The sheet names its ArUco dictionary by number (OpenCV loads only where it draws)."""
    import cv2

    from pipeline.capture.sheet import ARUCO_DICTIONARY

    assert ARUCO_DICTIONARY == cv2.aruco.DICT_4X4_50
