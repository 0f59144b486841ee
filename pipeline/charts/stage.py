"""The ``charts`` stage: decoded chart photos → ``chart.json`` (dissertation §5.4, §5.5).

``python -m pipeline charts DECODED.exr... --out DIR [--n N] [--grid auto|sheet|detect|...]
[--paints CSV]`` writes ``DIR/<stem>/chart.json`` and ``DIR/<stem>/cells.png`` (the measured
regions over the photo; flagged cells red) per capture, and ``DIR/contact_sheet.png``.

``chart.json`` (painted charts)::

    {"schema": 1, "kind": "painted", "source": ..., "source_sha256": ..., "grid": "sheet",
     "n": 8, "substrate": [L, a, b],
     "base": [[L, a, b] × N],          # B_i: paint i alone (column 0)
     "base_row": [[L, a, b] × N],      # paint j alone (row 0), a second measurement of B
     "composites": [[[L, a, b] × N] × N],   # C_ij: paint j glazed over paint i
     "cells": [{"row", "col", "lab", "spread_de76", "clipped_fraction", "flags"}, ...],
     "flagged": ["r3c4: clipped", ...],
     "colour_correction": {"method": "paints", "camera", "illuminant", "light_residual",
                           "paints": [...], "paper_lab": [L, a, b]}
                           # or {"method": "decode", "reason": ...}}

With ``--paints`` (the K/S table of the paints the chart is mixed from) the cells' colours
are corrected for those paints (:mod:`pipeline.charts.paint_correction`), where the
camera's sensitivities are known and decode measured a ColorChecker; otherwise they are the
decoder's, and ``chart.json`` says why.

A ColorChecker (``--grid colorchecker``) is a one-row chart of its 24 patches
(``"kind": "colorchecker"``, ``"patches"``). Failures name the cells: a grid of another
size than ``--n`` says, cells that are bare paper where paint belongs, or cells clipped
beyond measuring.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from pipeline import __version__
from pipeline.atomic import atomic_dir, write_json_atomic
from pipeline.capture.chart_grid import unit_cell_centre
from pipeline.capture.sheet import sheet_layout
from pipeline.charts.extract import (
    UNIT,
    CellColour,
    ChartGrid,
    colorchecker_grid,
    detect_cells_per_side,
    measure_grid,
    painted_area_grid,
    sheet_grid,
)
from pipeline.charts.paint_correction import (
    LIGHT_RESIDUAL_MAX,
    estimate_light,
    fit_paint_correction,
    known_camera,
    paint_corrected_Lab,
    paper_from_substrate,
)
from pipeline.colorimetry.colour_science import colour
from pipeline.colorimetry.correction import ColourCorrection, invert_correction
from pipeline.colorimetry.spectra import reflectance_to_Lab_d65
from pipeline.contact_sheet import finish_stage, thumbnail
from pipeline.decode.calibration import REC709_TO_XYZ
from pipeline.errors import InputError
from pipeline.geometry import apply_homography
from pipeline.image_io import read_image, to_srgb8
from pipeline.pigment.paints import Paints
from pipeline.png import write_png
from pipeline.progress import progress, report, sweep_stopped_run

SCHEMA_VERSION = 1
GRIDS = ("auto", "sheet", "detect", "colorchecker")
MISSING_DE2000 = 1.0
"""A painted cell this close to the bare substrate holds no paint."""


class ChartError(InputError):
    """A chart photo that cannot be turned into a chart table."""


def _name(cell: CellColour) -> str:
    return f"r{cell.row}c{cell.col}"


def locate_chart(image: np.ndarray, meta: dict, grid: str, n: int | None, where: str) -> ChartGrid:
    """The chart's grid in a decoded image, by sheet geometry, detection or ColorChecker.

    Raises
    ------
    ChartError
        No chart found, or a painted grid of another size than ``n``.
    """
    if grid == "auto":
        grid = "sheet" if meta.get("mode") == "sheet" else "detect"
    if grid == "colorchecker":
        found = colorchecker_grid(image)
        if found is None:
            raise ChartError(
                where, "no ColorChecker found", "photograph it whole, facing the camera"
            )
        return found
    if grid == "sheet":
        sheet = meta.get("sheet", {})
        if meta.get("mode") != "sheet" or sheet.get("layout") != "chart":
            raise ChartError(
                where,
                f"not decoded on the chart sheet (layout {sheet.get('layout')!r})",
                "paint the chart on the printed chart sheet, or pass --grid detect",
            )
        area = sheet_layout(sheet["paper"], "chart").cells[0]
        located = sheet_grid(area, n or 8, float(meta["px_per_mm"]))
    else:
        located = painted_area_grid(image, n or 8)
        if located is None:
            raise ChartError(
                where,
                "no painted grid found (no large four-sided painted area on paper)",
                "photograph the chart whole on a plain background, or use the chart sheet",
            )
    side = detect_cells_per_side(image, located.unit_to_image)
    if n is None:
        n = side - 1
    elif side != n + 1:
        raise ChartError(
            where,
            f"the painted grid has {side}×{side} cells (N = {side - 1} paints), "
            f"not {n + 1}×{n + 1} (N = {n})",
            f"pass --n {side - 1} (or set charts.n in params.yaml)",
        )
    if grid == "sheet":
        return sheet_grid(area, n, float(meta["px_per_mm"]))
    return ChartGrid(n + 1, n + 1, located.unit_to_image, located.source)


def paint_correction_refused(meta: dict, grid: ChartGrid, paints: Paints | None) -> str | None:
    """Why the paint-aware correction cannot be used on this capture (None: it can)."""
    model = meta.get("camera", {}).get("model")
    if paints is None:
        return "no paints declared (pass --paints, the K/S table of the paints mixed)"
    if grid.source == "colorchecker":
        return "a ColorChecker is not painted from the paints"
    if known_camera(model) is None:
        return f"the spectral sensitivities of camera {model!r} are not known"
    if "colorchecker_rgb" not in meta.get("colour_correction", {}):
        return "decode measured no ColorChecker, so the light is unknown"
    return None


def recolour_cells(
    cells: list[CellColour], grid: ChartGrid, meta: dict, paints: Paints | None
) -> tuple[list[CellColour], dict]:
    """Cells with their CIELAB from the paint-aware correction where it applies.

    The decoded cell colours are taken back to white-balanced camera RGB (inverting the
    decoder's correction) and corrected for the declared paints on the paper of the
    bare-paper cell, under the light the ColorChecker shows
    (:mod:`pipeline.charts.paint_correction`). Otherwise the cells keep
    the decoder's colours; the returned record (``chart.json``'s ``"colour_correction"``)
    says which, and why.
    """
    refused = paint_correction_refused(meta, grid, paints)
    decoded = meta.get("colour_correction", {})
    if refused is None:
        camera = known_camera(meta["camera"]["model"])
        light = estimate_light(camera, decoded["colorchecker_rgb"])
        if light.residual > LIGHT_RESIDUAL_MAX:
            refused = f"no known light explains the ColorChecker (residual {light.residual:.3f})"
    measured = [c for c in cells if np.all(np.isfinite(c.rgb))]
    if refused is None and (not measured or (measured[0].row, measured[0].col) != (0, 0)):
        refused = "the bare-paper cell r0c0 could not be measured"
    if refused is not None:
        return cells, {"method": "decode", "reason": refused}
    decoder = ColourCorrection(decoded["method"], np.array(decoded["matrix"]))
    rgb = invert_correction(decoder, np.array([c.rgb for c in measured]) @ REC709_TO_XYZ.T)
    paper = paper_from_substrate(rgb[0], camera, light)
    model = fit_paint_correction(paints, camera, light.illuminant, paper)
    Lab = paint_corrected_Lab(model, light, rgb)
    corrected = {(c.row, c.col): replace(c, Lab=v) for c, v in zip(measured, Lab, strict=True)}
    record = {
        "method": "paints",
        "camera": camera,
        "illuminant": light.illuminant,
        "light_residual": round(light.residual, 6),
        "paints": list(paints.names),
        "paper_lab": np.round(reflectance_to_Lab_d65(paper), 4).tolist(),
    }
    return [corrected.get((c.row, c.col), c) for c in cells], record


def chart_record(cells: list[CellColour], grid: ChartGrid, meta: dict, where: str) -> dict:
    """The ``chart.json`` object of a measured grid.

    Raises
    ------
    ChartError
        Cells clipped or outside the photo beyond measuring, or cells without paint.
    """
    unmeasured = [c for c in cells if not np.all(np.isfinite(c.Lab))]
    if unmeasured:
        raise ChartError(
            where,
            "cannot measure cell(s) "
            + ", ".join(f"{_name(c)} ({'/'.join(c.flags)})" for c in unmeasured),
            "retake the photo without glare on them (tilt the light or the chart), fully in frame",
        )
    cell_json = [
        {
            "row": c.row,
            "col": c.col,
            "lab": np.round(c.Lab, 4).tolist(),
            "spread_de76": round(c.spread_de76, 4),
            "clipped_fraction": round(c.clipped_fraction, 4),
            "flags": list(c.flags),
        }
        for c in cells
    ]
    record = {
        "schema": SCHEMA_VERSION,
        "pipeline_version": __version__,
        "source": meta.get("source"),
        "source_sha256": meta.get("source_sha256"),
        "grid": grid.source,
        "cells": cell_json,
        "flagged": [f"{_name(c)}: {', '.join(c.flags)}" for c in cells if c.flags],
    }
    if grid.source == "colorchecker":
        return {**record, "kind": "colorchecker", "patches": [c["lab"] for c in cell_json]}
    n = grid.rows - 1
    lab = {(c.row, c.col): c.Lab for c in cells}
    substrate = lab[(0, 0)]
    bare = [
        c
        for c in cells
        if (c.row, c.col) != (0, 0)
        and float(colour.delta_E(c.Lab, substrate, method="CIE 2000")) < MISSING_DE2000
    ]
    if bare:
        raise ChartError(
            where,
            "no paint in cell(s) " + ", ".join(_name(c) for c in bare) + " (they match the paper)",
            "paint every cell of the grid (row 0 and column 0: each paint alone)",
        )
    r = lambda v: np.round(v, 4).tolist()  # noqa: E731
    return {
        **record,
        "kind": "painted",
        "n": n,
        "substrate": r(substrate),
        "base": [r(lab[(i, 0)]) for i in range(1, n + 1)],
        "base_row": [r(lab[(0, j)]) for j in range(1, n + 1)],
        "composites": [[r(lab[(i, j)]) for j in range(1, n + 1)] for i in range(1, n + 1)],
    }


def cells_picture(
    image: np.ndarray, grid: ChartGrid, cells: list[CellColour], size: int = 1200
) -> np.ndarray:
    """8-bit picture: the chart outline (green) and each measured centre (white; red flagged)."""
    scale = min(1.0, size / max(image.shape[:2]))
    small = cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    picture = np.ascontiguousarray(to_srgb8(np.clip(small, 0, 1)))
    to_picture = np.diag([scale, scale, 1.0]) @ grid.unit_to_image
    outline = np.round(apply_homography(to_picture, UNIT)).astype(np.int32)
    cv2.polylines(picture, [outline], True, (30, 200, 30), 2)
    for c in cells:
        pts = apply_homography(to_picture, unit_cell_centre(grid.rows, grid.cols, c.row, c.col))
        x0, y0 = np.floor(pts.min(axis=0)).astype(int)
        x1, y1 = np.ceil(pts.max(axis=0)).astype(int)
        colour_rgb = (230, 30, 30) if c.flags else (255, 255, 255)
        cv2.rectangle(picture, (x0, y0), (x1, y1), colour_rgb, 2 if c.flags else 1)
    return picture


def extract_chart(
    path: Path, grid: str = "auto", n: int | None = None, paints: Paints | None = None
) -> tuple[dict, np.ndarray]:
    """``chart.json`` object and cells picture of one decoded capture (``<stem>.exr``).

    ``paints``: the paints the chart is mixed from (K and S), for the paint-aware colour
    correction (:func:`recolour_cells`).
    """
    path = Path(path)
    meta_path = path.with_suffix(".json")
    try:
        image, _ = read_image(path)
        meta = json.loads(meta_path.read_text())
    except (OSError, ValueError) as exc:
        raise ChartError(
            path, f"not a decoded capture ({exc})", "run decode on the photo first"
        ) from exc
    image = image[..., :3]
    located = locate_chart(image, meta, grid, n, str(path))
    cells, correction = recolour_cells(measure_grid(image, located), located, meta, paints)
    record = {**chart_record(cells, located, meta, str(path)), "colour_correction": correction}
    return record, cells_picture(image, located, cells)


def _correction_line(correction: dict) -> str:
    if correction["method"] == "paints":
        return (
            f"colours corrected for {len(correction['paints'])} paints, "
            f"{correction['camera']} under {correction['illuminant']} "
            f"(light residual {correction['light_residual']:.3f})"
        )
    return f"colours as decoded: {correction['reason']}"


def run_charts(
    inputs: list[Path],
    out_dir: Path,
    grid: str = "auto",
    n: int | None = None,
    paints: Paints | None = None,
) -> int:
    """Extract every decoded chart; one line per failure; exit status 2 when any failed."""
    sweep_stopped_run(out_dir, "charts")
    failed, tiles = 0, []
    for path in progress(inputs, desc="charts", unit="chart"):
        try:
            record, picture = extract_chart(path, grid, n, paints)
        except InputError as exc:
            report(f"error: {exc}")
            failed += 1
            continue
        with atomic_dir(out_dir / Path(path).stem) as tmp:
            write_json_atomic(tmp / "chart.json", record)
            write_png(tmp / "cells.png", picture)
        for line in record["flagged"]:
            report(f"note: {Path(path).stem}: {line}")
        report(f"note: {Path(path).stem}: {_correction_line(record['colour_correction'])}")
        tiles.append(
            (thumbnail(picture, 420), [Path(path).stem[-40:], f"{len(record['flagged'])} flagged"])
        )
    return finish_stage(
        out_dir, tiles, f"charts: {len(tiles)} of {len(inputs)} extracted into {out_dir}", failed
    )
