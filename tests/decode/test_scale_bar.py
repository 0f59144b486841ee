"""A scan's resolution from the scale bars printed on its sheet (the real 400-dpi scan)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from PIL import Image

from pipeline.decode.scale_bar import find_scale_bars
from pipeline.decode.stage import SCALE_BAR_MM
from tests.conftest import REAL_SCAN, run_pipeline


@pytest.fixture(scope="module")
def scan() -> np.ndarray:
    with Image.open(REAL_SCAN) as image:
        return np.asarray(image.convert("RGB"), np.float32) / 255.0


@pytest.mark.parametrize(("scale", "turns"), [(1.0, 0), (0.5, 1), (0.25, 2), (0.75, 3)])
def test_the_bars_give_the_scan_resolution_at_any_size_and_quarter_turn(scan, scale, turns):
    """100 to 400 dpi, turned by 0–270°: the two 2-inch bars measure the resolution the
    copy was made at within 1 % (the paint, the grid and the handwriting are no bars)."""
    image = np.rot90(scan, turns)
    if scale != 1.0:
        image = cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    bars = find_scale_bars(np.ascontiguousarray(image))
    assert bars is not None and len(bars.corners) == 2
    dpi = bars.px_per_mm(SCALE_BAR_MM) * 25.4
    assert dpi == pytest.approx(400 * scale, rel=0.01)


def test_a_resized_copy_that_still_claims_400_dpi_is_measured_by_its_bars(tmp_path, scan):
    """A copy resized to 1000 px wide keeps its 400-dpi tag: the bars say 122 dpi, the
    decode warns and uses them, and records both."""
    folder = tmp_path / "in"
    folder.mkdir()
    with Image.open(REAL_SCAN) as image:
        image.resize((1000, 1327), Image.LANCZOS).save(folder / "small.jpg", dpi=(400, 400))
    result = run_pipeline("decode", folder, "--capture", "scan", "--out", tmp_path / "out")
    assert result.returncode == 0, result.stderr
    assert "the scale bar measures 122 dpi, file metadata says 400 dpi" in result.stderr
    record = json.loads((tmp_path / "out" / "small.json").read_text())["scan_resolution"]
    assert record["source"] == "scale bar"
    assert record["stated_px_per_mm"] == pytest.approx(400 / 25.4, rel=1e-4)
    assert record["px_per_mm"] * 25.4 == pytest.approx(400 * 1000 / 3275, rel=0.01)
