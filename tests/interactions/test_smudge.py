"""Smudge pairs: before/after registration and the smudging operator against truth."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from pipeline.evaluation.smudge_eval import operator_error, registration_error
from pipeline.interactions.exemplar import ATTENUATED_SIDES
from pipeline.library import load
from tests.conftest import LIBRARY_SCHEMA, run_pipeline

STEM = "smudge-blue-nikon5100-D65-s8"


AFTER = ["--smudge-state", "after", "--pose-seed", "1008", "--exposure", "0.7"]
GREEN_PAIRS = 6
"""The green sheet paints the first six pairs (the same pairs as the blue one)."""


@pytest.fixture(scope="module")
def smudged(tmp_path_factory) -> Path:
    """One pairs sheet before and after smudging (camera moved, exposure changed), its
    ``smudges`` output in ``out/``; its first six pairs again in green (``green/``); and the
    after photo of another sheet (``other/``)."""
    root = tmp_path_factory.mktemp("smudge")
    green = ["--smear-paints", "red,green", "--pairs", str(GREEN_PAIRS)]
    for args, folder in (
        (["--seed", "8"], "raw"),
        (["--seed", "8", *AFTER], "raw"),
        (["--seed", "9", "--smudge-state", "after", "--pose-seed", "1009"], "other"),
        (["--seed", "8", *green], "green/raw"),
        (["--seed", "8", *AFTER, *green], "green/raw"),
    ):
        result = run_pipeline("simulate", "--kind", "smudge", *args, "--out", root / folder)
        assert result.returncode == 0, result.stderr
    for base in (root, root / "green"):
        decoded = base / "decoded"
        assert run_pipeline("decode", base / "raw", "--out", decoded).returncode == 0
        result = run_pipeline("smudges", base / "raw", "--decoded", decoded, "--out", base / "out")
        assert result.returncode == 0, result.stderr
    return root


def test_registration_and_operator_against_truth(smudged):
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


def test_smudge_regions_polylines_and_attenuation(smudged):
    """Every cell: Ω on the stroke, Ψ off it beyond Ω, the polylines closing Π, and the
    attenuation mask 0.5 on Ω's left, upper and right sides, whole at its exit (p6)."""
    folders = sorted(p.parent for p in (smudged / "out").glob("*/smudge.json"))
    assert len(folders) == 12
    for folder in folders:
        record = json.loads((folder / "smudge.json").read_text())
        with np.load(folder / "arrays.npz") as npz:
            a = {k: npz[k].astype(np.float32) for k in npz.files}
        omega, psi, stroke = (a[k].astype(bool) for k in ("omega", "psi", "background"))
        # Ω holds the pigment taken from the stroke, Ψ the pigment left on the paper.
        taken, left = a["operator"] < -0.1, (a["operator"] > 0.1) & ~stroke
        assert (taken & omega).sum() >= 0.9 * taken.sum(), folder.name
        assert (left & psi).sum() >= 0.9 * left.sum(), folder.name
        assert len(record["background"]["spine"]) >= 30, folder.name  # B vectorised too
        lines = {k: np.array(v) for k, v in record["polylines"].items()}
        chain = [lines[k] for k in ("p1-p5", "p5-p2", "p2-p4", "p4-p7")]
        chain += [lines["p3-p7"][::-1], lines["p3-p1"]]
        for first, then in zip(chain, chain[1:] + chain[:1], strict=True):
            assert np.allclose(first[-1], then[0]), folder.name
        fade = a["attenuation"]
        for name in ATTENUATED_SIDES:
            x, y = np.round(lines[name][len(lines[name]) // 2]).astype(int)
            assert 0.3 <= fade[y, x] <= 0.7, (folder.name, name, fade[y, x])
        x, y = np.round(record["key_points"]["p6"]).astype(int)
        assert fade[y, x] >= 0.95, (folder.name, fade[y, x])
        # u runs the way the tool moved: from where it took pigment to where it left it.
        u = np.nan_to_num(a["u"], nan=0.0)
        assert u[left].mean() > u[taken].mean(), folder.name


def test_smudging_operator_is_colour_independent(smudged):
    """The same six smudges in green: operators within 0.05 MAE of the blue ones (where
    either moved pigment) and within 0.05 of their own truth."""
    raw = smudged / "green" / "raw"
    truth = json.loads(next(raw.glob("*-before.truth.json")).read_text())
    rows = []
    for folder in sorted((smudged / "green" / "out").glob("*/smudge.json")):
        twin = smudged / "out" / folder.parent.name.replace("green", "blue")
        with np.load(folder.parent / "arrays.npz") as a, np.load(twin / "arrays.npz") as b:
            ours, blue = a["operator"].astype(float), b["operator"].astype(float)
        moved = (np.abs(ours) > 0.02) | (np.abs(blue) > 0.02)
        rows.append(
            (float(np.abs(ours - blue)[moved].mean()), operator_error(folder.parent, raw, truth))
        )
    print(
        "\ngreen vs blue smudging operator MAE per pair: "
        f"{np.round([r[0] for r in rows], 3).tolist()}; green vs truth "
        f"{np.round([r[1] for r in rows], 3).tolist()}"
    )
    assert len(rows) == GREEN_PAIRS
    assert max(r[0] for r in rows) <= 0.05 and max(r[1] for r in rows) <= 0.05


def test_smudge_library_release(smudged, tmp_path):
    result = run_pipeline(
        "release", "--kind", "smudge", "--name", "smudge", "--version", "1.0.0",
        "--stage-dir", smudged / "out", "--out", tmp_path,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    library = load(tmp_path / "smudge" / "1.0.0")
    jsonschema.validate(library.manifest, json.loads(LIBRARY_SCHEMA.read_text()))
    assert library.kind == "smudge" and len(library.exemplars) == 12
    assert {s["capture"] for s in library.manifest["sources"]} == {
        f"{STEM}-before",
        f"{STEM}-after",
    }
    exemplar = library.exemplars[0]
    assert exemplar.array("attenuation").shape == exemplar.operator.shape
    assert exemplar.details["registration"]["inliers"] > 100


def test_photos_of_different_sheets_do_not_register(smudged):
    other = next((smudged / "other").glob("*-after.dng"))
    result = run_pipeline(
        "smudges", smudged / "raw" / f"{STEM}-before.dng", other,
        "--decoded", smudged / "decoded", "--out", smudged / "wrong",
    )  # fmt: skip
    assert result.returncode == 2
    assert "matches agree on the print, but the paint does not" in result.stderr
    assert not list((smudged / "wrong").glob("*/smudge.json"))
