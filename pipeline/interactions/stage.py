"""The ``interactions`` stage for smear pairs (dissertation §3.5.2, §3.7.3).

``python -m pipeline interactions DECODED.exr... --out DIR`` takes decoded captures of the
``pairs`` sheet and writes, per cell, ``DIR/<stem>-NN/``:

- ``arrays.npz``: ``operator`` (float16, share of background paint per pixel, 0 outside Π),
  ``foreground``, ``background``, ``omega``, ``psi`` (uint8 masks), ``u``, ``v`` (float16,
  F's parameterisation in the brush's direction, NaN outside F) — cell-crop px;
- ``interaction.json``: cell and crop origin (rectified px), the key points p1…p7 and the
  eight polylines (:mod:`pipeline.interactions.region`), F's and B's vector
  representations (spine samples, ribs, from the vectorize code), the pure paints' colours,
  the trailing/overlap length ratio of §3.7.3;
- ``contact.png``: Ω (green), Ψ (yellow), the polylines, and the operator beside it;

plus ``DIR/contact_sheet.png``. A cell that cannot be read (no overlap, one paint colour)
is reported on one line; the others go on.
"""

from __future__ import annotations

import json
from functools import partial
from pathlib import Path

import numpy as np

from pipeline import __version__
from pipeline.atomic import atomic_dir, write_json_atomic, write_npz_atomic
from pipeline.capture.sheet import rect_to_px_slices, render_ink, sheet_layout
from pipeline.colorimetry.cielab import XYZ_to_Lab
from pipeline.contact_sheet import finish_stage, thumbnail
from pipeline.decode.calibration import REC709_TO_XYZ
from pipeline.errors import InputError
from pipeline.image_io import read_image, to_srgb8
from pipeline.interactions.exemplar import (
    background_vectors,
    interaction_region,
    lightness_of,
    region_arrays,
    region_overlay,
    region_record,
)
from pipeline.interactions.region import EmptyCell, RegionError, overlap_region
from pipeline.interactions.separate import (
    ABSORBANCE_BASIS,
    SeparationError,
    separate,
)
from pipeline.parallel import ItemResult, run_items
from pipeline.png import write_png
from pipeline.progress import progress, report, sweep_stopped_run
from pipeline.vectorize.stage import VectorizeError

CUT_REACH_PX = 3.0
"""B's pixels this close to F are where F cuts B; their hull spans B's hidden part."""


class InteractionError(InputError):
    """A pair cell or capture the stage cannot turn into an interaction exemplar."""


def _paint_Lab(paper_rgb: np.ndarray, absorbance: np.ndarray) -> list[float]:
    """CIELAB of a pure paint from its absorbance in :data:`ABSORBANCE_BASIS`."""
    wide = (ABSORBANCE_BASIS @ paper_rgb) * np.exp(-absorbance)
    XYZ = REC709_TO_XYZ @ np.linalg.solve(ABSORBANCE_BASIS, wide)
    return np.round(XYZ_to_Lab(XYZ, REC709_TO_XYZ.sum(axis=1)), 3).tolist()


def write_pair(
    folder: Path, arrays: dict, record_name: str, record: dict, picture
) -> tuple[np.ndarray, list[str]]:
    """One interaction exemplar's folder, atomically: ``arrays.npz``, its JSON, ``contact.png``.

    Returns its tile for the stage's contact sheet (the picture, captioned with the id).
    """
    with atomic_dir(folder) as tmp:
        write_npz_atomic(tmp / "arrays.npz", arrays)
        write_json_atomic(tmp / record_name, record)
        write_png(tmp / "contact.png", picture)
    return thumbnail(picture, 360), [folder.name[-28:]]


def extract_smear(rgb: np.ndarray, ignore: np.ndarray, params: dict, where: str) -> dict:
    """Masks, operator, key points and vectors of one smear cell.

    Raises
    ------
    EmptyCell
        No paint in the cell.
    InteractionError
        One paint colour, too little paint, no overlap, or an overlap that does not cross.
    """
    min_px = int(params["min_piece_px"])
    try:
        sep = separate(rgb, ignore, min_px)
        L = lightness_of(rgb)
        omega = overlap_region(sep.foreground, sep.background_visible, CUT_REACH_PX)
    except (SeparationError, RegionError, VectorizeError) as exc:
        raise InteractionError(
            where, str(exc), "check the pair: two colours, F crossing B"
        ) from exc
    bg_json = background_vectors(
        L, np.clip(sep.amount, 0, 1), sep.background_visible | omega, params, where
    )
    try:
        region = interaction_region(
            L, np.clip(sep.amount, 0, 1), sep.foreground, omega, ~sep.foreground, sep.share,
            params, where,
        )  # fmt: skip
    except (RegionError, VectorizeError) as exc:
        raise InteractionError(where, str(exc), "cross the background stroke fully") from exc
    paper = np.median(rgb[~ignore], axis=0)
    pi = omega | region.psi
    operator = np.where(pi, sep.share, 0.0)
    return {
        "arrays": {
            "operator": operator.astype(np.float16),
            "foreground": sep.foreground.astype(np.uint8),
            "background": (sep.background_visible | omega).astype(np.uint8),
            **region_arrays(region),
        },
        "record": {
            **region_record(region),
            "background": bg_json,
            "paints_lab": {
                "foreground": _paint_Lab(paper, sep.a_fg),
                "background": _paint_Lab(paper, sep.a_bg),
            },
            "operator_mean_in_pi": round(float(sep.share[pi].mean()), 4),
        },
    }


def contact_picture(rgb: np.ndarray, result: dict) -> np.ndarray:
    """The cell with Ω, Ψ and the polylines (:func:`region_overlay`), and the operator."""
    a = result["arrays"]
    photo = region_overlay(to_srgb8(np.clip(rgb, 0, 1)), a, result["record"]["polylines"])
    op = np.round(np.clip(a["operator"].astype(np.float32), 0, 1) * 255).astype(np.uint8)
    return np.hstack([photo, np.dstack([op] * 3)])


def pair_cells(image: np.ndarray, meta: dict, inset_mm: float, where: str):
    """(cell number, window, rgb crop, printed-ink mask) of each cell of a pairs sheet."""
    if meta.get("mode") != "sheet" or meta["sheet"].get("layout") != "pairs":
        raise InteractionError(
            where,
            f"not decoded on the pairs sheet (layout {meta.get('sheet', {}).get('layout')!r})",
            "photograph smear pairs on the printed pairs sheet",
        )
    ppm = float(meta["px_per_mm"])
    sheet = sheet_layout(meta["sheet"]["paper"], "pairs")
    ink = render_ink(sheet, ppm)[: image.shape[0], : image.shape[1]] > 0.02
    for k, cell in enumerate(sheet.cells):
        window = rect_to_px_slices(cell, ppm, inset_mm)
        yield k + 1, window, image[window][..., :3], ink[window]


def smear_one(cell: tuple, path: Path, meta: dict, params: dict, out_dir: Path) -> ItemResult:
    """Extract and write one cell of a smear capture; ``skipped`` when it is unpainted."""
    number, window, rgb, ink = cell
    exemplar_id = f"{Path(path).stem}-{number:02d}"
    try:
        result = extract_smear(rgb, ink, params, f"{path} cell {number}")
    except EmptyCell:
        return ItemResult("skipped")
    except InteractionError as exc:
        return ItemResult("failed", [f"error: {exc}"])
    record = {
        "id": exemplar_id,
        "kind": "smear",
        "pipeline_version": __version__,
        "source": {
            "file": meta["source"],
            "sha256": meta["source_sha256"],
            "capture": Path(path).stem,
        },
        "cell": number,
        "origin_px": [int(window[1].start), int(window[0].start)],
        "size_px": [int(rgb.shape[1]), int(rgb.shape[0])],
        "px_per_mm": float(meta["px_per_mm"]),
        **result["record"],
    }
    picture = contact_picture(rgb, result)
    tile = write_pair(out_dir / exemplar_id, result["arrays"], "interaction.json", record, picture)
    return ItemResult("done", tile=tile)


def run_interactions(inputs: list[Path], out_dir: Path, params: dict, inset_mm: float) -> int:
    """Every smear cell of every capture, on every core; one line per failure; exit status."""
    sweep_stopped_run(out_dir, "interactions")
    failed, tiles, total = 0, [], 0
    for path in progress(inputs, desc="interactions", unit="capture"):
        try:
            image, _ = read_image(path)
            meta = json.loads(Path(path).with_suffix(".json").read_text())
            cells = list(pair_cells(image, meta, inset_mm, str(path)))
        except (OSError, ValueError, InteractionError) as exc:
            report(f"error: {exc}")
            failed += 1
            continue
        work = partial(smear_one, path=path, meta=meta, params=params, out_dir=out_dir)
        outcomes, done = run_items(work, cells, desc=Path(path).stem, unit="pair", out_dir=out_dir)
        total += outcomes["done"] + outcomes["failed"]
        failed += outcomes["failed"]
        tiles += done
    return finish_stage(
        out_dir,
        tiles,
        f"interactions: {len(tiles)} of {total} pairs extracted into {out_dir}",
        failed,
    )
