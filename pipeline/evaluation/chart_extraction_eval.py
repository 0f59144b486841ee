"""Evaluate the ``charts`` stage against the simulator's chart truth (docs/architecture.md §0).

Per simulated chart capture: ΔE2000 of every measured cell against its true D65 CIELAB
(the glare cell left out), beside the oracle limit of the same camera, light and decoder
correction (:func:`pipeline.evaluation.decode_eval.oracle_Lab`) for the same cells — how
well any extraction through the decoder's colours could do with what the camera saw. The
paint-aware correction (``chart.json``'s ``"colour_correction"``, method ``paints``) knows
which spectra to expect and goes below that limit.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pipeline.colorimetry.colour_science import colour
from pipeline.evaluation.decode_eval import oracle_Lab


def evaluate_chart_capture(truth_path: Path, chart_path: Path, decoded_meta_path: Path) -> dict:
    """Cell errors, the oracle limit and whether the glare cell was flagged."""
    truth = json.loads(Path(truth_path).read_text())
    chart = json.loads(Path(chart_path).read_text())
    meta = json.loads(Path(decoded_meta_path).read_text())
    glare = tuple(truth["chart"].get("glare_cell") or (-1, -1))
    measured = {(c["row"], c["col"]): c for c in chart["cells"]}
    cells = [c for c in truth["chart"]["cells"] if (c["row"], c["col"]) != glare]
    true_Lab = np.array([c["lab_d65"] for c in cells])
    ours = np.array([measured[(c["row"], c["col"])]["lab"] for c in cells])
    correction = meta["colour_correction"]
    limit_Lab = oracle_Lab(
        truth,
        correction["method"],
        correction["source"],
        Path(truth_path).with_name(Path(truth_path).name.removesuffix(".truth.json") + ".dng"),
        np.array([c["reflectance"] for c in cells]),
    )
    de = np.asarray(colour.delta_E(ours, true_Lab, method="CIE 2000"))
    limit = np.asarray(colour.delta_E(limit_Lab, true_Lab, method="CIE 2000"))
    return {
        "camera": truth["camera"],
        "illuminant": truth["illuminant"],
        "paper_colour": truth["paper_colour"],
        "tilt_deg": truth["pose"]["tilt_deg"],
        "cells": len(cells),
        "delta_e2000_mean": float(de.mean()),
        "delta_e2000_max": float(de.max()),
        "delta_e2000_mean_limit": float(limit.mean()),
        "delta_e2000_max_limit": float(limit.max()),
        "extraction_excess_mean": float(np.abs(de - limit).mean()),
        "flagged": chart["flagged"],
        "glare_cell": list(glare) if glare != (-1, -1) else None,
        "glare_cell_flagged": glare != (-1, -1) and "clipped" in measured[glare]["flags"],
    }
