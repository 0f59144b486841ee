"""The ``interactions`` stage and smear libraries on simulated smear sheets (truth beside)."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from pipeline.colorimetry.spectra import reflectances_colorchecker, xyz_weights_d65
from pipeline.decode.calibration import REC709_TO_XYZ
from pipeline.evaluation.smear_eval import evaluate_pair
from pipeline.interactions.region import POLYLINE_NAMES
from pipeline.interactions.separate import absorbance, separate
from pipeline.interactions.stage import InteractionError, extract_smear
from pipeline.library import load
from pipeline.params import load_params
from pipeline.simulate.smear import PAINTS
from tests.conftest import LIBRARY_SCHEMA, run_pipeline

SEED = 31
OTHER_PAINTS_PAIRS = 6
"""The orange-over-cyan sheet paints the first six pairs (the same pairs as red over blue)."""


@pytest.fixture(scope="module")
def smears(tmp_path_factory) -> dict:
    """A sheet of 12 smear pairs red over blue (run with a capture not decoded on the sheet,
    which must fail alone), and its first six pairs again in orange over cyan."""
    root = tmp_path_factory.mktemp("smear")
    out = {}
    for paints, extra in (("red,blue", []), ("orange,cyan", ["--pairs", OTHER_PAINTS_PAIRS])):
        raw, decoded, found = (root / paints / k for k in ("raw", "decoded", "interactions"))
        result = run_pipeline(
            "simulate", "--kind", "smear", "--smear-paints", paints, "--seed", SEED,
            "--out", raw, *extra,
        )  # fmt: skip
        assert result.returncode == 0, result.stderr
        assert run_pipeline("decode", raw, "--out", decoded).returncode == 0
        inputs = [decoded]
        if paints == "red,blue":
            dng = next(raw.glob("*.dng"))
            unrectified = root / "no-sheet"
            assert run_pipeline("decode", dng, "--out", unrectified, "--no-sheet").returncode == 0
            inputs.insert(0, unrectified)
        result = run_pipeline("interactions", *inputs, "--out", found)
        out[paints] = {"raw": raw, "dir": found, "stderr": result.stderr, "code": result.returncode}
    return out


def _pairs(run: dict) -> list[Path]:
    return sorted(p.parent for p in run["dir"].glob("*/interaction.json"))


def test_smear_regions_and_operator_against_truth(smears):
    run = smears["red,blue"]
    rows = [evaluate_pair(folder, run["raw"]) for folder in _pairs(run)]
    print(f"\nsmear pairs extracted: {len(rows)} of 12")
    for r in rows:
        print(
            f"  {r['id'][-2:]} {'wet' if r['wet'] else 'dry'} {r['angle_deg']:5.1f}°: "
            f"Ω IoU {r['omega_iou']:.3f}  Ψ IoU {r['psi_iou']:.3f}  "
            f"operator MAE {r['operator_mae']:.3f}"
        )
    omega = np.array([r["omega_iou"] for r in rows])
    psi = np.array([r["psi_iou"] for r in rows])
    mae = np.array([r["operator_mae"] for r in rows])
    print(
        f"  operator MAE max {mae.max():.3f}; Ω IoU mean {omega.mean():.3f}, ≥ 0.9 for "
        f"{np.sum(omega >= 0.9)}; Ψ IoU ≥ 0.8 for {np.sum(psi >= 0.8)}"
    )
    assert len(rows) == 12
    assert mae.max() <= 0.05
    assert omega.min() >= 0.9 and psi.min() >= 0.8  # every pair, 23–88° crossings


def test_operators_are_colour_independent(smears):
    """The same pairs painted orange over cyan: operators within 0.05 of red over blue."""
    base, other = smears["red,blue"], smears["orange,cyan"]
    assert other["code"] == 0, other["stderr"]  # the six unpainted cells are skipped
    folders = _pairs(other)
    assert len(folders) == OTHER_PAINTS_PAIRS
    rows = []
    for folder in folders:
        twin = base["dir"] / folder.name.replace("orange-cyan", "red-blue")
        with np.load(folder / "arrays.npz") as a, np.load(twin / "arrays.npz") as b:
            pi = (a["omega"] | a["psi"] | b["omega"] | b["psi"]).astype(bool)
            apart = np.abs(a["operator"].astype(float) - b["operator"].astype(float))[pi].mean()
        truth = evaluate_pair(folder, other["raw"])["operator_mae"]
        rows.append((folder.name[-2:], float(apart), truth))
    print("\norange/cyan vs red/blue operator MAE, orange/cyan vs truth:")
    for cell, apart, truth in rows:
        print(f"  {cell}: {apart:.3f}  {truth:.3f}")
    assert max(r[1] for r in rows) <= 0.05 and max(r[2] for r in rows) <= 0.05


def test_absorbance_basis_keeps_the_share_linear():
    """Mixtures of true paint spectra decompose to their true share in the chosen basis
    (in Rec. 709, orange/cyan reads about half its share: why the basis is there)."""
    cc, weights = reflectances_colorchecker(), xyz_weights_d65()
    paper = np.full(cc.shape[1], 0.85)
    to_709 = np.linalg.inv(REC709_TO_XYZ)
    betas = np.array([0.1, 0.25, 0.4, 0.55])
    for fg, bg in (("red", "blue"), ("orange", "cyan"), ("green", "magenta")):
        r_f, r_b = cc[PAINTS[fg]], cc[PAINTS[bg]]
        spectra = [r_f, r_b] + [r_f ** (1 - b) * r_b**b for b in betas]
        rgb = np.array([to_709 @ (s @ weights) for s in [paper, *spectra]])
        A = absorbance(rgb[1:], rgb[0])
        pure = np.stack([A[0], A[1]], axis=1)
        xy = A[2:] @ np.linalg.pinv(pure).T
        share = xy[:, 1] / xy.sum(axis=1)
        print(f"{fg}/{bg}: true {betas.tolist()} → {np.round(share, 3).tolist()}")
        assert np.abs(share - betas).max() <= 0.03


def test_eight_polylines_close_the_interaction_region(smears):
    for folder in _pairs(smears["red,blue"]):
        record = json.loads((folder / "interaction.json").read_text())
        assert record["polyline_order"] == list(POLYLINE_NAMES)
        lines = {k: np.array(v) for k, v in record["polylines"].items()}
        assert all(len(lines[k]) >= 2 for k in POLYLINE_NAMES)
        chain = [
            lines["p1-p5"], lines["p5-p2"], lines["p2-p4"], lines["p4-p7"],
            lines["p3-p7"][::-1], lines["p3-p1"],
        ]  # fmt: skip
        for a, b in zip(chain, chain[1:] + chain[:1], strict=True):
            assert np.allclose(a[-1], b[0]), folder.name  # each polyline starts where one ends
        keys = record["key_points"]
        assert sorted(keys) == [f"p{k}" for k in range(1, 8)]
        for name in POLYLINE_NAMES:
            first, last = name.split("-")
            assert np.allclose(lines[name][0], keys[first]) and np.allclose(
                lines[name][-1], keys[last]
            )


def _synthetic_cell(bars: list[tuple[slice, slice, np.ndarray]]) -> np.ndarray:
    rgb = np.full((300, 300, 3), 0.8)
    for rows, cols, absorbance_ in bars:
        rgb[rows, cols] = 0.8 * np.exp(-absorbance_)
    return rgb


def test_bad_smear_input_is_named(smears):
    params = load_params("vectorize")
    red, blue = np.array([0.1, 1.6, 1.4]), np.array([1.5, 0.9, 0.15])
    apart = _synthetic_cell(
        [(slice(40, 90), slice(30, 270), red), (slice(180, 230), slice(30, 270), blue)]
    )
    with pytest.raises(InteractionError, match="do not overlap"):
        extract_smear(apart, np.zeros((300, 300), bool), params, "apart")
    one = _synthetic_cell(
        [(slice(40, 90), slice(30, 270), red), (slice(30, 270), slice(120, 170), red)]
    )
    with pytest.raises(InteractionError, match="only one paint colour"):
        extract_smear(one, np.zeros((300, 300), bool), params, "one colour")
    crossing = _synthetic_cell(
        [(slice(120, 170), slice(30, 270), blue), (slice(30, 270), slice(120, 170), red)]
    )
    sep = separate(crossing, None, 200)
    assert sep.foreground[60, 145] and not sep.foreground[145, 60]  # the warmer paint is F
    # A photo not decoded on the pairs sheet: one clear line, the other capture still done.
    run = smears["red,blue"]
    assert run["code"] == 2 and "not decoded on the pairs sheet" in run["stderr"]
    assert run["stderr"].count("error:") == 1
    assert len(_pairs(run)) == 12


def test_smear_library_release(smears, tmp_path):
    """Released through the library format: verified on load, schema-valid, byte-stable."""
    run = smears["red,blue"]
    manifests = []
    for out in ("a", "b"):
        result = run_pipeline(
            "release", "--kind", "smear", "--name", "smear", "--version", "1.0.0",
            "--stage-dir", run["dir"], "--out", tmp_path / out,
        )  # fmt: skip
        assert result.returncode == 0, result.stderr
        manifests.append((tmp_path / out / "smear" / "1.0.0" / "library.json").read_bytes())
    assert manifests[0] == manifests[1]
    library = load(tmp_path / "a" / "smear" / "1.0.0")
    schema = json.loads(LIBRARY_SCHEMA.read_text())
    jsonschema.validate(library.manifest, schema)
    assert library.kind == "smear" and len(library.exemplars) == 12
    exemplar = library.exemplars[0]
    with np.load(run["dir"] / exemplar.id / "arrays.npz") as npz:
        assert np.array_equal(exemplar.operator, npz["operator"].astype(np.float32))
    assert exemplar.details["polyline_order"] == list(POLYLINE_NAMES)
    assert (library.path / "contact_sheet.png").is_file()
    assert (library.path / f"previews/{exemplar.id}.operator.png").is_file()
