"""The simulator's DNG writer: LibRaw reads back exactly what was written."""

from __future__ import annotations

import numpy as np
import rawpy

from pipeline.decode.raw_input import dng_colour_matrix, read_linear
from pipeline.simulate.dng import write_dng


def test_dng_round_trip(tmp_path):
    rng = np.random.default_rng(3)
    mosaic = rng.integers(600, 16000, (64, 96)).astype(np.uint16)
    matrix = np.array([[0.9, -0.2, -0.1], [-0.4, 1.2, 0.2], [-0.1, 0.3, 0.7]])
    path = tmp_path / "x.dng"
    write_dng(
        path,
        mosaic,
        cfa_pattern="RGGB",
        black_level=600,
        white_level=16383,
        xyz_to_camera=matrix,
        as_shot_neutral=np.array([0.5, 1.0, 0.7]),
        make="Simulated",
        model="Test",
    )
    with rawpy.imread(str(path)) as raw:
        assert np.array_equal(raw.raw_image_visible, mosaic)
        assert "".join(raw.color_desc.decode()[i] for i in raw.raw_pattern.ravel()) == "RGGB"
        assert raw.white_level == 16383 and list(raw.black_level_per_channel) == [600] * 4
        np.testing.assert_allclose(raw.camera_whitebalance[:3], [2.0, 1.0, 1 / 0.7], rtol=1e-5)
    np.testing.assert_allclose(dng_colour_matrix(path), matrix, atol=1e-6)


def test_linear_decode_scale(tmp_path):
    """A flat mosaic halfway between black and white decodes to 0.5 in every channel."""
    mosaic = np.full((64, 64), 600 + (16383 - 600) // 2, np.uint16)
    path = tmp_path / "flat.dng"
    write_dng(
        path,
        mosaic,
        cfa_pattern="RGGB",
        black_level=600,
        white_level=16383,
        xyz_to_camera=np.eye(3),
        as_shot_neutral=np.ones(3),
        make="Simulated",
        model="Flat",
    )
    capture = read_linear(path)
    np.testing.assert_allclose(capture.rgb[8:-8, 8:-8], 0.5, atol=1e-4)
    assert capture.make == "Simulated"
