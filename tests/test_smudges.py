"""Smudge pairs: before/after registration and the smudging operator against truth."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import run_pipeline

from pipeline.evaluation.smudge_eval import operator_error, registration_error

STEM = "smudge-blue-nikon5100-D65-s8"


@pytest.fixture(scope="module")
def smudged(tmp_path_factory) -> Path:
    """One pairs sheet before and after smudging (camera moved, exposure changed); and the
    after photo of another sheet."""
    root = tmp_path_factory.mktemp("smudge")
    for args in (
        ["--seed", "8"],
        ["--seed", "8", "--smudge-state", "after", "--pose-seed", "1008", "--exposure", "0.7"],
        [
            "--seed",
            "9",
            "--smudge-state",
            "after",
            "--pose-seed",
            "1009",
            "--out",
            str(root / "other"),
        ],
    ):
        out = [] if "--out" in args else ["--out", str(root / "raw")]
        result = run_pipeline("simulate", "--kind", "smudge", *args, *out)
        assert result.returncode == 0, result.stderr
    assert run_pipeline("decode", root / "raw", "--out", root / "decoded").returncode == 0
    return root


def test_registration_and_operator_against_truth(smudged):
    result = run_pipeline(
        "smudges", smudged / "raw", "--decoded", smudged / "decoded", "--out", smudged / "out"
    )
    assert result.returncode == 0, result.stderr
    raw = smudged / "raw"
    before = json.loads((raw / f"{STEM}-before.truth.json").read_text())
    after = json.loads((raw / f"{STEM}-after.truth.json").read_text())
    reg = json.loads((smudged / "out" / f"{STEM}.registration.json").read_text())
    corner = registration_error(reg, before, after)
    errors = [
        operator_error(d.parent, raw, before)
        for d in sorted((smudged / "out").glob("*/smudge.json"))
    ]
    print(
        f"\nsmudge registration: {reg['inliers']} inliers of {reg['matches']} matches, inlier RMS "
        f"{reg['inlier_rms_px']:.3f} px, corner error {corner:.3f} px, paint IoU {reg['paint_iou']}"
        f"\nsmudging operator MAE per pair: {np.round(errors, 3).tolist()}"
    )
    assert corner <= 1.0 and reg["inlier_rms_px"] <= 0.5
    assert len(errors) == 12 and max(errors) <= 0.05


def test_photos_of_different_sheets_do_not_register(smudged):
    other = next((smudged / "other").glob("*-after.dng"))
    result = run_pipeline(
        "smudges", smudged / "raw" / f"{STEM}-before.dng", other,
        "--decoded", smudged / "decoded", "--out", smudged / "wrong",
    )  # fmt: skip
    assert result.returncode == 2
    assert "matches agree on the print, but the paint does not" in result.stderr
    assert not list((smudged / "wrong").glob("*/smudge.json"))
