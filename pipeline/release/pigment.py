"""Release a pigment library: a measured chart, its fitted models and their pictures (§5.5).

``processed/libraries/<name>/<version>/``::

    library.json               manifest (kind "pigment", ``exemplars`` empty, ``pigment``)
    chart/chart.json           the chart table (charts stage output)
    models/<method>.json       fitted alpha, rbf and km models (plain JSON, never pickles)
    pictures/chart.png         the measured chart's cells (row 0 / column 0: paints alone)
    pictures/<method>.png      each model's prediction of the chart, beside the measured one
    contact_sheet.png          all of them

Fits are deterministic (fixed restarts' seeds), JSON is sorted and rounded, pictures are
pure functions of the numbers: the same chart and params give the same bytes.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from pipeline.atomic import dumps_json
from pipeline.colorimetry.colour_science import colour
from pipeline.contact_sheet import contact_sheet
from pipeline.errors import InputError
from pipeline.pigment.fitting import fit, km_primaries
from pipeline.pigment.objectives import Chart
from pipeline.pigment.paints import d65_weights
from pipeline.pigment.prediction import predict
from pipeline.png import png_bytes
from pipeline.release.assemble import check_release_target
from pipeline.release.folder import ReleaseFolder, immutable_release

METHODS = ("alpha", "rbf", "km")
KM_WAVELENGTHS_NM = np.arange(380.0, 751.0, 10.0)
"""The spectral grid whose D65 weights the KM model's 8 bands are summed from."""
CELL_PX = 40


def chart_from_json(record: dict, where: str) -> Chart:
    """The model-fitting view of a ``chart.json`` (painted charts only).

    Raises
    ------
    InputError
        A ColorChecker or any other chart without base and composite colours.
    """
    if record.get("kind") != "painted":
        raise InputError(
            where,
            f"a {record.get('kind')!r} chart has no composites to fit pigment models on",
            "release a painted compositing chart (charts stage output)",
        )
    return Chart(
        np.array(record["base"]), np.array(record["composites"]), np.array(record["substrate"])
    )


def _round(obj):
    """Floats rounded to 10 significant digits, recursively (stable JSON across BLAS builds)."""
    if isinstance(obj, float):
        return float(f"{obj:.10g}")
    if isinstance(obj, list):
        return [_round(v) for v in obj]
    if isinstance(obj, dict):
        return {k: _round(v) for k, v in obj.items()}
    return obj


def chart_picture(B: np.ndarray, C: np.ndarray, S: np.ndarray) -> np.ndarray:
    """8-bit sRGB picture of a chart table laid out as painted ((N+1)² cells)."""
    n = len(B)
    lab = np.empty((n + 1, n + 1, 3))
    lab[0, 0], lab[1:, 0], lab[0, 1:], lab[1:, 1:] = S, B, B, C
    rgb = colour.XYZ_to_sRGB(colour.Lab_to_XYZ(lab))
    cells = np.round(np.clip(rgb, 0, 1) * 255).astype(np.uint8)
    picture = cv2.resize(cells, None, fx=CELL_PX, fy=CELL_PX, interpolation=cv2.INTER_NEAREST)
    picture[::CELL_PX] = picture[:, ::CELL_PX] = 255
    return picture


def assemble_pigment_library(
    name: str, version: str, chart_path: Path, params: dict, out_root: Path
) -> Path:
    """Fit every model on the chart and write the release; return its folder.

    Raises
    ------
    InputError
        A chart that is not a painted compositing chart, or an existing version.
    """
    target = check_release_target(name, version, out_root)
    record = json.loads(Path(chart_path).read_text())
    chart = chart_from_json(record, str(chart_path))
    models = {
        "alpha": fit(chart, "alpha"),
        "rbf": fit(chart, "rbf"),
        "km": fit(
            chart,
            "km",
            weights=d65_weights(KM_WAVELENGTHS_NM),
            k=km_primaries(params.get("k", "auto")),
        ),
    }
    tiles = []
    n = len(chart.B)
    with immutable_release(target) as tmp:
        folder = ReleaseFolder(tmp)
        put = folder.put
        put("chart/chart.json", dumps_json(record).encode())
        measured = chart_picture(chart.B, chart.C, chart.S)
        put("pictures/chart.png", png_bytes(measured))
        tiles.append((measured, ["measured chart"]))
        errors = {}
        for method in METHODS:
            model = _round(models[method])
            put(f"models/{method}.json", dumps_json(model).encode())
            fg = np.broadcast_to(chart.B[None, :, :], (n, n, 3))
            bg = np.broadcast_to(chart.B[:, None, :], (n, n, 3))
            predicted = predict(model, fg, bg)
            de = float(np.linalg.norm(predicted - chart.C, axis=-1).mean())
            errors[method] = round(de, 4)
            picture = chart_picture(chart.B, predicted, chart.S)
            put(f"pictures/{method}.png", png_bytes(picture))
            tiles.append((picture, [f"{method}: training ΔE76 {de:.2f}"]))
        put("contact_sheet.png", png_bytes(contact_sheet(tiles, columns=4)))
        folder.write_manifest(
            name,
            version,
            "pigment",
            params,
            [
                {
                    "capture": Path(record.get("source") or "chart").stem,
                    "file": record.get("source") or "",
                    "sha256": record.get("source_sha256") or "",
                }
            ],
            [],
            pigment={
                "chart": "chart/chart.json",
                "models": {m: f"models/{m}.json" for m in METHODS},
                "training_de76": errors,
                "n": n,
                # Cells the charts stage flagged (clipped, non-uniform) are fitted as
                # measured; they are listed so a maintainer can decide to repaint.
                "flagged": record.get("flagged", []),
            },
        )
    return target
