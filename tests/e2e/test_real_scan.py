"""The real 400-dpi scan of 20 dry-brush strokes (no fiducials, a printed 4 × 5 grid)."""

from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pytest

from pipeline.evaluation.spine_eval import centring_offsets, inside_fraction, principal_span
from pipeline.vectorize.stage import closed_region
from tests.conftest import REAL_SCAN, REPO, run_pipeline

SCAN = REAL_SCAN
# The printed grid of this sheet, read off the scan by a person (px at 10 px/mm after the
# scan's declared 400 dpi is resampled): row and column lines. Cell k (01–20, row-major)
# holds printed number k in its lower-right corner.
GRID_ROWS_PX = (84, 593, 1101, 1609, 2117, 2625)
GRID_COLS_PX = (24, 534, 1040, 1546, 2056)


@pytest.fixture(scope="module")
def scan_outputs(tmp_path_factory):
    root = tmp_path_factory.mktemp("scan")
    for args in (
        ("decode", SCAN, "--out", root / "decoded"),
        ("mask", root / "decoded", "--out", root / "mask"),
        ("vectorize", root / "mask", "--out", root / "vector"),
    ):
        result = run_pipeline(*args)
        assert result.returncode == 0, result.stderr
    sheet = REPO / "processed" / "test-contact-sheets"
    sheet.mkdir(parents=True, exist_ok=True)
    shutil.copy(root / "vector" / "contact_sheet.png", sheet / "real_scan_spines.png")
    shutil.copy(root / "mask" / "captures.png", sheet / "real_scan_exemplars.png")
    print(f"\ncontact sheets of the real scan: {sheet}/real_scan_*.png")
    return root


def test_twenty_exemplars_in_printed_order(scan_outputs):
    folders = sorted(p for p in (scan_outputs / "mask").iterdir() if p.is_dir())
    assert [p.name[-2:] for p in folders] == [f"{k:02d}" for k in range(1, 21)]
    for k, folder in enumerate(folders):
        record = json.loads((folder / "exemplar.json").read_text())
        x0, y0, x1, y1 = record["bbox_px"]
        mask = cv2.imread(str(folder / "mask.png"), 0) > 0
        ys, xs = np.nonzero(mask)
        cx, cy = x0 + xs.mean(), y0 + ys.mean()
        row, col = divmod(k, 4)
        # Its stroke sits in the cell of its printed number, and is one piece.
        assert GRID_COLS_PX[col] < cx < GRID_COLS_PX[col + 1], folder.name
        assert GRID_ROWS_PX[row] < cy < GRID_ROWS_PX[row + 1], folder.name
        assert record["pieces"] == 1
        # Not a digit or label (big), not merged with a neighbour or a grid line (no larger
        # than about one cell: a stroke may poke a little over its cell's lines).
        cell_w = GRID_COLS_PX[col + 1] - GRID_COLS_PX[col]
        cell_h = GRID_ROWS_PX[row + 1] - GRID_ROWS_PX[row]
        assert mask.sum() > 5000
        assert x1 - x0 < 1.3 * cell_w and y1 - y0 < 1.3 * cell_h, folder.name


def test_automatic_spines_inside_spanning_and_centred(scan_outputs):
    medians, report = [], []
    for k in range(1, 21):
        name = f"{SCAN.stem}-{k:02d}"
        mask = cv2.imread(str(scan_outputs / "mask" / name / "mask.png"), 0) > 0
        region = closed_region(mask, 15)  # the stroke with the gaps between bristles closed
        vector = json.loads((scan_outputs / "vector" / name / "vector.json").read_text())
        spine = np.array(vector["spine"])
        inside, span = inside_fraction(region, spine), principal_span(region, spine)
        offset = float(np.median(centring_offsets(region, spine)))
        medians.append(offset)
        report.append(f"{k:02d}: inside {inside:.3f} span {span:.2f} offset {offset:.3f}")
        assert inside >= 0.98, report[-1]
        assert span >= 0.80, report[-1]
    print("\n" + "\n".join(report))
    print(f"centring: median {np.median(medians):.3f}, worst {max(medians):.3f} of the width")
    assert np.median(medians) <= 0.08
    assert max(medians) <= 0.2
