"""The ``charts`` stage on photographed simulated charts, the real ColorChecker and bad input."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pipeline.colorimetry.colour_science import colour
from pipeline.colorimetry.spectra import COLORIMETER, colorchecker_reference_Lab
from pipeline.evaluation.chart_extraction_eval import evaluate_chart_capture
from pipeline.pigment.paints import DEFAULT_PAINTS_CSV
from tests.conftest import LIBRARY_SCHEMA, REPO, TEST_DATA, run_pipeline

PAINTS = DEFAULT_PAINTS_CSV
REAL_DNG = TEST_DATA / "colorchart_canon550d.dng"
# (illuminant, seed, extra simulate arguments): tilts up to 25°, one cell under glare; one
# through an ideal colorimetric camera (exact D65 rendition: the error is extraction's).
CHARTS = [
    ("D65", 11, ["--glare-cell", "3,4"]),
    ("A", 12, []),
    ("FL11", 13, []),
    ("D65", 14, ["--camera", COLORIMETER]),
    ("Planckian 4350 K", 15, []),  # a tungsten-like light between the library's
    ("D65", 16, ["--paper-colour", "cream"]),  # the sheet on cream paper
]


def _simulate(out: Path, illuminant: str, seed: int, *extra: str) -> Path:
    result = run_pipeline(
        "simulate", "--kind", "chart", "--paints", PAINTS, "--illuminant", illuminant,
        "--seed", seed, "--tilt-max", "25", "--out", out, *extra,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    return Path(result.stdout.strip())


@pytest.fixture(scope="module")
def charts(tmp_path_factory) -> dict:
    """Four photographed charts (D65 with a glare cell, A, FL11; D65 through the ideal
    colorimeter): simulate → decode → charts."""
    root = tmp_path_factory.mktemp("charts")
    for illuminant, seed, extra in CHARTS:
        _simulate(root / "raw", illuminant, seed, *extra)
    assert run_pipeline("decode", root / "raw", "--out", root / "decoded").returncode == 0
    result = run_pipeline(
        "charts", root / "decoded", "--out", root / "charts", "--n", "8", "--paints", PAINTS
    )
    assert result.returncode == 0, result.stderr
    return {"root": root, "stderr": result.stderr}


def _evaluate(root: Path, stem: str, charts_dir: str = "charts") -> dict:
    return evaluate_chart_capture(
        root / "raw" / f"{stem}.truth.json",
        root / charts_dir / stem / "chart.json",
        root / "decoded" / f"{stem}.json",
    )


def test_cell_extraction_against_truth(charts):
    """Under D65 mean ≤ 1.0 and max ≤ 2.5 ΔE2000 (also on cream paper); under A, FL11 and
    a 4350 K black body within 0.5 (mean) of the decode evaluation's oracle; the glare cell
    flagged; the light recognised.

    The oracle: a noise-free camera through the decoder's ColorChecker-fitted correction.
    The paint-aware correction (the chart's paints declared) goes below it, because it
    knows which spectra to expect.
    """
    root = charts["root"]
    print("\nchart cells vs truth, ΔE2000 (decode oracle: noise-free camera, its correction):")
    for stem in sorted(p.name for p in (root / "charts").iterdir() if p.is_dir()):
        r = _evaluate(root, stem)
        correction = json.loads((root / "charts" / stem / "chart.json").read_text())[
            "colour_correction"
        ]
        print(
            f"  {r['camera']:20s} {r['illuminant']:5s} {r['paper_colour']:6s} "
            f"tilt {r['tilt_deg']:4.1f}°: "
            f"mean {r['delta_e2000_mean']:.2f} max {r['delta_e2000_max']:.2f} | "
            f"decode oracle mean {r['delta_e2000_mean_limit']:.2f} "
            f"max {r['delta_e2000_max_limit']:.2f} | light {correction['illuminant']} | "
            f"flagged {r['flagged']}"
        )
        assert correction["method"] == "paints"
        if r["illuminant"].startswith("Planckian"):  # the nearest black body of the grid
            assert correction["illuminant"] in ("Planckian 4300 K", "Planckian 4400 K")
        else:
            assert correction["illuminant"] == r["illuminant"]
        assert r["delta_e2000_mean"] <= r["delta_e2000_mean_limit"] + 0.5
        if r["illuminant"] == "D65":
            assert r["delta_e2000_mean"] <= 1.0 and r["delta_e2000_max"] <= 2.5
        if r["glare_cell"] is not None:
            assert r["glare_cell_flagged"], r["flagged"]
        else:
            assert r["flagged"] == [], r["flagged"]
    assert "r3c4: clipped" in charts["stderr"]


def test_without_declared_paints_the_decoder_colours_stay(charts, tmp_path):
    """No ``--paints``: the cells keep the decoder's colours (said in chart.json and on
    stderr), within 0.2 ΔE2000 (mean) of that correction's oracle under each light — above
    the D65 goal on the Nikon, which is what the paint-aware correction is for."""
    root = charts["root"]
    decoded = sorted((root / "decoded").glob("*nikon5100*.exr"))
    result = run_pipeline("charts", *decoded, "--out", tmp_path)
    assert result.returncode == 0, result.stderr
    assert result.stderr.count("colours as decoded: no paints declared (pass --paints") == 5
    print("\nNikon, decoder's colours vs paint-aware, ΔE2000 mean / max:")
    for exr in decoded:
        chart = json.loads((tmp_path / exr.stem / "chart.json").read_text())
        assert chart["colour_correction"]["method"] == "decode"
        r = evaluate_chart_capture(
            root / "raw" / f"{exr.stem}.truth.json",
            tmp_path / exr.stem / "chart.json",
            root / "decoded" / f"{exr.stem}.json",
        )
        ours = _evaluate(root, exr.stem)
        print(
            f"  {r['illuminant']:5s} {r['paper_colour']:6s}: "
            f"{r['delta_e2000_mean']:.2f} / {r['delta_e2000_max']:.2f} "
            f"(oracle {r['delta_e2000_mean_limit']:.2f}) vs "
            f"{ours['delta_e2000_mean']:.2f} / {ours['delta_e2000_max']:.2f}"
        )
        assert abs(r["delta_e2000_mean"] - r["delta_e2000_mean_limit"]) <= 0.2
        assert ours["delta_e2000_mean"] < r["delta_e2000_mean"] - 0.5


def test_chart_json_layout(charts):
    """B, C and S in the documented shape; the two measurements of each paint alone agree."""
    root = charts["root"]
    chart = json.loads(next((root / "charts").glob("*A-s12/chart.json")).read_text())
    assert chart["kind"] == "painted" and chart["n"] == 8 and chart["grid"] == "sheet"
    B, row, C = (np.array(chart[k]) for k in ("base", "base_row", "composites"))
    assert B.shape == (8, 3) and row.shape == (8, 3) and C.shape == (8, 8, 3)
    assert len(chart["cells"]) == 81 and len(chart["substrate"]) == 3
    agreement = np.asarray(colour.delta_E(B, row, method="CIE 2000"))
    print(f"\npaint alone in row 0 vs column 0: ΔE2000 mean {agreement.mean():.2f}")
    assert agreement.mean() <= 1.0


def test_chart_photographed_without_the_sheet(charts):
    """Grid found from the painted area's outline in the unrectified photo (perspective).

    Without the sheet there is no flat field (the lens's vignetting stays) and the light is
    read off a ColorChecker photographed in a corner, so the cells are further from the
    truth than with the sheet, but within 2.2 ΔE2000 mean.
    """
    root = charts["root"]
    stem = next((root / "charts").glob("*D65-s11")).name
    assert (
        run_pipeline(
            "decode", root / "raw" / f"{stem}.dng", "--out", root / "nosheet", "--no-sheet"
        ).returncode
        == 0
    )
    result = run_pipeline(
        "charts", root / "nosheet" / f"{stem}.exr", "--out", root / "detected",
        "--grid", "detect", "--paints", PAINTS,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    chart = json.loads((root / "detected" / stem / "chart.json").read_text())
    assert chart["grid"] == "detected" and chart["n"] == 8  # N detected from the gutters
    assert chart["colour_correction"]["method"] == "paints"
    assert len([c for c in chart["cells"] if not c["flags"]]) == 80
    detected = evaluate_chart_capture(
        root / "raw" / f"{stem}.truth.json",
        root / "detected" / stem / "chart.json",
        root / "nosheet" / f"{stem}.json",
    )
    sheet = _evaluate(root, stem)
    print(
        f"\ncells vs truth, ΔE2000 mean / max: without the sheet "
        f"{detected['delta_e2000_mean']:.2f} / {detected['delta_e2000_max']:.2f}, "
        f"with it {sheet['delta_e2000_mean']:.2f} / {sheet['delta_e2000_max']:.2f}"
    )
    assert detected["delta_e2000_mean"] <= 2.2


def test_real_colorchecker_as_a_one_row_chart(tmp_path):
    assert run_pipeline("decode", REAL_DNG, "--out", tmp_path, "--no-sheet").returncode == 0
    result = run_pipeline(
        "charts", tmp_path / "colorchart_canon550d.exr", "--out", tmp_path / "c", "--grid",
        "colorchecker", "--paints", PAINTS,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    chart = json.loads((tmp_path / "c" / "colorchart_canon550d" / "chart.json").read_text())
    assert chart["kind"] == "colorchecker" and len(chart["patches"]) == 24
    assert "not painted" in chart["colour_correction"]["reason"]
    de = np.asarray(
        colour.delta_E(np.array(chart["patches"]), colorchecker_reference_Lab(), method="CIE 2000")
    )
    print(
        f"\nreal Canon 550D ColorChecker, cells vs colour-science reference: ΔE2000 mean "
        f"{de.mean():.2f}, max {de.max():.2f} (the decode's correction was fitted on this chart)"
    )
    assert de.mean() <= 3.5


def test_bad_charts_name_the_cells(charts, tmp_path):
    """Wrong grid size, missing cells, fully clipped cells, no chart: one clear line each."""
    root = charts["root"]
    _simulate(
        tmp_path / "raw", "D65", 21, "--chart-n", "6", "--glare-cell", "2,5", "--glare-sigma", "5"
    )
    _simulate(tmp_path / "raw", "D65", 22, "--chart-n", "6", "--missing-cells", "2,3;4,1")
    assert run_pipeline("decode", tmp_path / "raw", "--out", tmp_path / "decoded").returncode == 0

    good = next((root / "decoded").glob("*A-s12.exr"))
    wrong_n = run_pipeline("charts", good, "--out", tmp_path / "o1", "--n", "6")
    assert wrong_n.returncode == 2
    assert "9×9 cells (N = 8 paints), not 7×7" in wrong_n.stderr and "--n 8" in wrong_n.stderr

    clipped = next((tmp_path / "decoded").glob("*s21.exr"))
    result = run_pipeline("charts", clipped, good, "--out", tmp_path / "o2")
    assert result.returncode == 2
    lines = [ln for ln in result.stderr.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1, result.stderr
    assert "cannot measure cell(s) r2c5 (clipped)" in lines[0]
    # A photo not decoded on the chart sheet cannot use the sheet's grid.
    dng = next((root / "raw").glob("*A-s12.dng"))
    decoded = run_pipeline("decode", dng, "--out", tmp_path / "nosheet", "--no-sheet")
    assert decoded.returncode == 0
    other = run_pipeline(
        "charts", tmp_path / "nosheet" / f"{dng.stem}.exr", "--grid", "sheet", "--out", tmp_path
    )
    assert other.returncode == 2 and "not decoded on the chart sheet" in other.stderr
    bare = run_pipeline("charts", next((tmp_path / "decoded").glob("*s22.exr")), "--out", tmp_path)
    assert bare.returncode == 2 and "no paint in cell(s) r2c3, r4c1" in bare.stderr
    assert (tmp_path / "o2" / good.stem / "chart.json").is_file()  # the good one still done
    assert not (tmp_path / "o2" / clipped.stem).exists()  # nothing half-written


def test_pigment_library_release_is_reproducible(charts, tmp_path):
    """chart → alpha, rbf, km in a verified pigment library; twice, with two jobs and with
    one, at the same time → the same bytes (the KM primaries chosen the same way too)."""
    import jsonschema

    from pipeline.library.reader import load
    from pipeline.pigment.prediction import predict

    chart_json = next((charts["root"] / "charts").glob("*A-s12/chart.json"))
    command = [sys.executable, "-m", "pipeline", "release", "--kind", "pigment"]
    command += ["--name", "acrylic", "--version", "1.0.0", "--chart", str(chart_json)]
    releases = {
        out: subprocess.Popen(
            [*command, "--out", str(tmp_path / out)],
            cwd=REPO,
            env={**os.environ, "PYTHONPATH": str(REPO), "PIPELINE_JOBS": jobs},
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for out, jobs in (("a", "2"), ("b", "1"))
    }
    for release in releases.values():
        _, stderr = release.communicate(timeout=600)
        assert release.returncode == 0, stderr
    a, b = (load(tmp_path / out / "acrylic" / "1.0.0") for out in ("a", "b"))
    assert a.manifest["manifest_sha256"] == b.manifest["manifest_sha256"]
    for name in a.manifest["files"]:
        assert (a.path / name).read_bytes() == (b.path / name).read_bytes(), name
    schema = json.loads(LIBRARY_SCHEMA.read_text())
    jsonschema.validate(a.manifest, schema)
    chart = json.loads(chart_json.read_text())
    B, C = np.array(chart["base"]), np.array(chart["composites"])
    errors = {}
    for method in ("alpha", "rbf", "km"):
        model = a.pigment_model(method)
        fg = np.broadcast_to(B[None], C.shape)
        bg = np.broadcast_to(B[:, None], C.shape)
        errors[method] = float(np.linalg.norm(predict(model, fg, bg) - C, axis=-1).mean())
    print(f"\nphotographed thin chart (A light), training ΔE76: {errors}")
    assert errors["km"] <= 1.5 and errors["km"] < errors["alpha"]
    assert errors == pytest.approx(a.manifest["pigment"]["training_de76"], abs=1e-3)
