"""Non-RAW inputs (OpenImageIO) are linearised; a photo without any marker falls back to
an unrectified decode with a warning."""

from __future__ import annotations

import json

import numpy as np

from pipeline.image_io import read_image
from pipeline.png import write_png
from tests.conftest import run_pipeline


def test_srgb_png_without_sheet_is_linearised(tmp_path):
    image = np.full((300, 400, 3), 230, np.uint8)  # paper: sRGB 230 is linear 0.7913
    image[100:200, 100:300] = 128  # sRGB 128 is linear 0.2158
    write_png(tmp_path / "in" / "scan.png", image)
    result = run_pipeline("decode", tmp_path / "in" / "scan.png", "--out", tmp_path / "out")
    assert result.returncode == 0, result.stderr
    assert "no capture-sheet marker visible" in result.stderr
    meta = json.loads((tmp_path / "out" / "scan.json").read_text())
    assert meta["mode"] == "no_sheet" and meta["source_kind"] == "image"
    assert meta["white_balance"]["source"] == "paper"
    decoded, _ = read_image(tmp_path / "out" / "scan.exr")
    assert decoded.shape == (300, 400, 3)
    # Paper white balance sets the paper to 1; linear ratios survive.
    np.testing.assert_allclose(decoded[10:50, 10:50].mean(axis=(0, 1)), 1.0, atol=2e-3)
    np.testing.assert_allclose(
        decoded[120:180, 120:280].mean(axis=(0, 1)), 0.2158 / 0.7913, atol=2e-3
    )
