"""Bad input: one readable line per bad file, the others decoded, nothing partial left."""

from __future__ import annotations

import json

import numpy as np
import pytest
import tifffile

from pipeline.image_io import write_exr
from pipeline.simulate.capture import simulate_capture
from pipeline.simulate.dng import write_dng
from tests.conftest import REAL_SCAN, run_pipeline


def _rewrite(src, dst, mosaic):
    """Write a new DNG with ``src``'s colour tags around another mosaic."""
    with tifffile.TiffFile(src) as tif:
        tags = tif.pages[0].tags
        cm = np.array(tags[50721].value, float).reshape(-1, 2)
        neutral = np.array(tags[50728].value, float).reshape(-1, 2)
        black, white = tags[50714].value, tags[50717].value
    write_dng(
        dst,
        mosaic,
        cfa_pattern="RGGB",
        black_level=int(np.ravel(black)[0]),
        white_level=int(np.ravel(white)[0]),
        xyz_to_camera=(cm[:, 0] / cm[:, 1]).reshape(3, 3),
        as_shot_neutral=neutral[:, 0] / neutral[:, 1],
        make="Simulated",
        model="cut",
    )


@pytest.fixture(scope="module")
def bad_session(tmp_path_factory):
    root = tmp_path_factory.mktemp("bad")
    good = simulate_capture(root / "in", medium="charcoal", seed=5, tilt_max_deg=10)
    truth = json.loads(good.with_name(good.stem + ".truth.json").read_text())
    mosaic = tifffile.imread(good)
    data = good.read_bytes()
    (root / "in" / "truncated.dng").write_bytes(data[: len(data) // 2])
    (root / "in" / "random.CR2").write_bytes(np.random.default_rng(0).bytes(200_000))
    (root / "in" / "empty.NEF").write_bytes(b"")
    # Markers cut off: a crop holding only the top-left marker.
    corners = np.array(truth["fiducial_corners_capture_px"]["0"])
    x1, y1 = (corners.max(axis=0) + 400).astype(int) // 2 * 2
    _rewrite(good, root / "in" / "cutoff.dng", mosaic[:y1, :x1])
    black = np.full_like(mosaic, truth["raw"]["black_level"])
    _rewrite(good, root / "in" / "black.dng", black)
    # A JPEG cut off at a third (its decoder fills the missing rows with grey) and an EXR
    # of NaN pixels.
    scan = REAL_SCAN.read_bytes()
    (root / "in" / "cutjpeg.jpg").write_bytes(scan[: len(scan) // 3])
    write_exr(root / "in" / "nan.exr", np.full((64, 64, 3), np.nan, np.float32), {})
    # What a decode killed mid-write leaves: a dot-file temporary and a staging folder.
    (root / "out").mkdir()
    (root / "out" / f".{good.stem}.tmp999-1.exr").write_bytes(b"half")
    (root / "out" / f".{good.stem}.tmp999-1").mkdir()
    inputs = sorted(p for p in (root / "in").iterdir() if p.is_file() and ".truth" not in p.name)
    result = run_pipeline("decode", *inputs, "--out", root / "out")
    return root, good, result


def test_exit_status_two(bad_session):
    _, _, result = bad_session
    assert result.returncode == 2


def test_one_line_per_bad_file_naming_it_and_the_fix(bad_session):
    _, _, result = bad_session
    errors = [line for line in result.stderr.splitlines() if line.startswith("error:")]
    expected = {
        "truncated.dng": "re-copy",
        "random.CR2": "not a readable RAW",
        "empty.NEF": "empty file",
        "cutoff.dng": "corner markers in frame",
        "black.dng": "all-black",
        "cutjpeg.jpg": "Premature end of JPEG file",
        "nan.exr": "4096 pixels are NaN or infinite",
    }
    assert len(errors) == len(expected), result.stderr
    for name, phrase in expected.items():
        lines = [e for e in errors if name in e]
        assert len(lines) == 1, (name, result.stderr)
        assert phrase in lines[0], lines[0]


def test_good_capture_still_decoded_and_nothing_partial(bad_session):
    """Only the good capture's three outputs and the contact sheet: no file of a bad one,
    and the temporaries a killed run left are swept (and said so)."""
    root, good, result = bad_session
    assert f"removed {root / 'out' / f'.{good.stem}.tmp999-1.exr'}" in result.stderr
    names = sorted(p.name for p in (root / "out").iterdir())
    assert names == sorted(
        [f"{good.stem}.exr", f"{good.stem}.json", f"{good.stem}.preview.png", "contact_sheet.png"]
    )
