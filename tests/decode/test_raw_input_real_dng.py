"""A real camera RAW (Canon EOS 550D DNG of a ColorChecker Passport) decodes without a sheet."""

from __future__ import annotations

import json

import numpy as np

from pipeline.image_io import read_image
from tests.conftest import TEST_DATA, run_pipeline

REAL_DNG = TEST_DATA / "colorchart_canon550d.dng"


def test_real_dng_colorchecker_calibration(tmp_path):
    result = run_pipeline("decode", REAL_DNG, "--out", tmp_path, "--no-sheet")
    assert result.returncode == 0, result.stderr
    meta = json.loads((tmp_path / "colorchart_canon550d.json").read_text())
    assert meta["mode"] == "no_sheet"
    assert meta["white_balance"]["source"] == "colorchecker"
    assert meta["colour_correction"]["source"] == "colorchecker"
    assert meta["camera"]["make"] == "Canon"
    checker = meta["colorchecker"]
    print(
        f"\nreal Canon 550D ColorChecker: ΔE2000 mean {checker['delta_e2000_mean']:.2f}, "
        f"max {checker['delta_e2000_max']:.2f} (24 patches vs colour-science reference)"
    )
    assert checker["delta_e2000_mean"] <= 3.5
    # The chart sits in the lower middle of the frame (see the preview).
    box = np.array(checker["box_px"])
    assert 500 < box[:, 0].mean() < 1250 and 600 < box[:, 1].mean() < 950
    image, attributes = read_image(tmp_path / "colorchart_canon550d.exr")
    assert image.shape == (1156, 1734, 3)
    assert attributes["exemplar:source_sha256"] == meta["source_sha256"]
    assert json.loads(attributes["exemplar:ccm"])["source"] == "colorchecker"
