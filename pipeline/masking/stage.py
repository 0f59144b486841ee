"""The ``mask`` stage: decoded captures → one folder per exemplar (docs/architecture.md §3).

Per exemplar, under ``<out>/<exemplar_id>/`` (fixed names):

- ``mask.png`` 1-bit stroke region; ``alpha.png`` 16-bit coverage; ``lightness.png``
  16-bit paper-relative L* / 100 (paper = 1);
- ``rgba.exr`` linear Rec.709 colour with the alpha matte as its fourth channel;
- ``exemplar.json`` the record: source capture, cell, bbox in rectified px, px/mm, paper
  white, matte parameters, warnings.

Exemplar ids are ``<capture stem>-NN``: NN is the sheet cell number, or the reading-order
position (rows, then columns of a printed grid) for a capture without the sheet.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import cv2
import numpy as np

from pipeline import __version__
from pipeline.atomic import atomic_dir, write_json_atomic
from pipeline.capture.sheet import mm_to_px, rect_to_px_slices, render_ink, sheet_layout
from pipeline.contact_sheet import contact_sheet, thumbnail
from pipeline.errors import InputError
from pipeline.geometry import apply_homography
from pipeline.image_io import read_image, to_srgb8, write_exr
from pipeline.masking.matte import (
    MATTE_KINDS,
    alpha_matte,
    darkening,
    full_cover_darkening,
    lightness_L,
    noise_floor,
    stroke_mask,
)
from pipeline.masking.paper import luminance, paper_field
from pipeline.masking.segment import (
    bridge_pieces,
    inpaint_printed,
    line_positions,
    printed_lines,
    reading_order,
    stroke_regions,
)
from pipeline.parallel import ItemResult, isolated_map
from pipeline.png import write_png
from pipeline.progress import report, sweep_stopped_run


@dataclass
class MaskedExemplar:
    """One exemplar cut out of a capture, ready to write."""

    exemplar_id: str
    rgb: np.ndarray
    alpha: np.ndarray
    lightness_L: np.ndarray
    mask: np.ndarray
    record: dict


@dataclass
class MaskedCapture:
    """All exemplars of one capture, plus what the contact sheet shows."""

    exemplars: list[MaskedExemplar]
    overview: np.ndarray
    notes: list[str] = field(default_factory=list)


def _px(params: dict, key: str, ppm: float) -> int:
    return max(0, round(float(params[key]) * ppm))


def _touches(bbox: tuple[int, int, int, int], rows: slice, cols: slice) -> bool:
    x0, y0, x1, y1 = bbox
    return x0 <= cols.start or y0 <= rows.start or x1 >= cols.stop or y1 >= rows.stop


def _valid_area(meta: dict, shape: tuple[int, int], ppm: float, inset_mm: float):
    """Where exemplars may lie (the sheet's cells), the printed ink, and the cell windows."""
    if meta.get("mode") != "sheet":
        return np.ones(shape, bool), None, []
    sheet = sheet_layout(meta["sheet"]["paper"], meta["sheet"]["layout"])
    valid = np.zeros(shape, bool)
    windows = []
    for cell in sheet.cells:
        window = rect_to_px_slices(cell, ppm, inset_mm)
        valid[window] = True
        windows.append(window)
    printed = render_ink(sheet, ppm)[: shape[0], : shape[1]] > 0.02
    return valid & in_frame(meta, shape, ppm), printed, windows


def in_frame(meta: dict, shape: tuple[int, int], ppm: float, inset_mm: float = 2.0) -> np.ndarray:
    """Rectified pixels that the photograph actually saw (a tilted shot may cut a corner).

    The capture frame is mapped through the inverse of the decode's homography and shrunk
    by ``inset_mm`` (the frame edge is dark from vignetting and resampling).
    """
    H = np.array(meta["sheet"]["homography_mm_to_capture"], np.float64)
    w, h = meta["capture_size"]
    corners = np.array([[0, 0], [w, 0], [w, h], [0, h]], np.float64)
    mm = apply_homography(np.linalg.inv(H), corners)
    px = np.round(mm_to_px(mm, ppm)).astype(np.int32)
    frame = cv2.fillPoly(np.zeros(shape, np.uint8), [px.reshape(-1, 1, 2)], 1)
    inset = max(1, round(inset_mm * ppm))
    return cv2.erode(frame, np.ones((2 * inset + 1,) * 2, np.uint8)) > 0


def mask_capture(
    image: np.ndarray, meta: dict, stem: str, params: dict, matte: str
) -> MaskedCapture:
    """Cut one decoded capture into exemplars (pure: arrays and records in, arrays out).

    Parameters
    ----------
    image
        ``(H, W, 3)`` linear Rec.709 decoded capture.
    meta
        The decode record (``mode``, ``sheet``, ``px_per_mm``).
    stem
        Capture stem; exemplar ids are ``<stem>-NN``.
    params
        ``params.yaml: mask``.
    matte
        A key of :data:`pipeline.masking.matte.MATTE_KINDS`.

    Raises
    ------
    InputError
        No resolution known, or nothing that looks like a stroke in the capture.
    """
    if matte not in MATTE_KINDS:
        raise ValueError(f"unknown matte {matte!r}; choose one of {', '.join(MATTE_KINDS)}")
    ppm = meta.get("px_per_mm")
    if not ppm:
        raise InputError(
            stem,
            "the capture's resolution is unknown (no sheet and no declared scan dpi)",
            "photograph it on the capture sheet, scan it at a known dpi, or pass --px-per-mm",
        )
    ppm = float(ppm)
    rgb = image[..., :3]
    Y = luminance(rgb)
    valid, printed, windows = _valid_area(meta, Y.shape, ppm, float(params["cell_inset_mm"]))
    Y_paper = paper_field(Y, ppm)
    D = darkening(Y, Y_paper)
    if printed is None:
        horizontal, vertical = printed_lines(D, ppm)
        printed = horizontal | vertical
        row_lines, col_lines = line_positions(horizontal, 1), line_positions(vertical, 0)
    else:
        row_lines = col_lines = np.zeros(0)
    D = np.where(valid, inpaint_printed(D, printed), 0.0).astype(np.float32)

    closing = _px(params, "closing_mm", ppm)
    floor = noise_floor(D, valid & (D < 0.1) & ~printed)
    rough = stroke_mask(D, max(2.0 * floor, 0.1), closing)
    core = cv2.erode(rough.astype(np.uint8), np.ones((7, 7), np.uint8)) > 0
    D_full = full_cover_darkening(D, core, matte)
    alpha = alpha_matte(D, D_full, floor)
    max_hole = round(float(params["max_hole_mm2"]) * ppm**2)
    mask = stroke_mask(alpha, float(params["mask_threshold"]), closing, max_hole) & valid
    labels, regions = stroke_regions(
        mask, ppm, float(params["min_area_mm2"]), float(params["min_half_width_mm"])
    )
    if not regions:
        raise InputError(
            stem,
            "no stroke found (everything is paper, specks or printed marks)",
            "check the capture shows the painted strokes and is exposed correctly",
        )

    centroids = np.array([r.centroid for r in regions])
    notes = []
    groups: list[tuple[int, int | None, list[int]]] = []
    joined_cells: set[int] = set()  # exemplar numbers of scan cells whose pieces were joined
    if windows:
        for k, (rows, cols) in enumerate(windows):
            members = [
                i
                for i, (cx, cy) in enumerate(centroids)
                if rows.start <= cy < rows.stop and cols.start <= cx < cols.stop
            ]
            # A region along the cell's edge beside one inside it is not paint but light
            # falling off at the frame or the table showing; the inside one is the stroke.
            inner = [i for i in members if not _touches(regions[i].bbox, rows, cols)]
            if inner and len(inner) < len(members):
                notes.append(f"{stem}: cell {k + 1:02d}: dark region along its edge ignored")
                members = inner
            if members:
                groups.append((k + 1, k + 1, members))
    else:
        # Without the sheet's cells: one exemplar per stroke, in reading order. Where the
        # scan's printed grid gives cells, the pieces of one cell are one stroke (a dry
        # stroke's bristle marks fall apart at a low resolution).
        order, cells = reading_order(centroids, row_lines, col_lines)
        of_cell: dict[int, int] = {}
        for i in order:
            cell = (
                None if cells[i, 0] < 0 else int(cells[i, 0] * (len(col_lines) - 1) + cells[i, 1])
            )
            if cell is not None and cell in of_cell:
                groups[of_cell[cell]][2].append(int(i))
                joined_cells.add(groups[of_cell[cell]][0])
                continue
            if cell is not None:
                of_cell[cell] = len(groups)
            groups.append((len(groups) + 1, None if cell is None else cell + 1, [int(i)]))
        joined = sum(len(members) - 1 for _, _, members in groups)
        if joined:
            notes.append(f"{stem}: pieces joined to the stroke of their cell: {joined}")

    margin = _px(params, "margin_mm", ppm)
    if windows and len(groups) < len(windows):
        empty = sorted(set(range(1, len(windows) + 1)) - {g[0] for g in groups})
        notes.append(f"{stem}: empty cells {', '.join(f'{c:02d}' for c in empty)} (skipped)")
    exemplars = []
    h, w = Y.shape
    lightness = lightness_L(Y, Y_paper)
    for number, cell, members in groups:
        region = np.isin(labels, [regions[i].labels_index for i in members])
        x0 = max(0, min(regions[i].bbox[0] for i in members) - margin)
        y0 = max(0, min(regions[i].bbox[1] for i in members) - margin)
        x1 = min(w, max(regions[i].bbox[2] for i in members) + margin)
        y1 = min(h, max(regions[i].bbox[3] for i in members) + margin)
        if windows:
            rows, cols = windows[number - 1]
            x0, y0 = max(x0, cols.start), max(y0, rows.start)
            x1, y1 = min(x1, cols.stop), min(y1, rows.stop)
        crop = (slice(y0, y1), slice(x0, x1))
        if number in joined_cells:  # one stroke's pieces: one region, for its spine
            region = region.copy()
            region[crop] = bridge_pieces(region[crop], 2 * closing + 1)
        reach = cv2.dilate(region[crop].astype(np.uint8), np.ones((2 * margin + 1,) * 2, np.uint8))
        warnings = []
        touches = region[crop]
        if touches[0].any() or touches[-1].any() or touches[:, 0].any() or touches[:, -1].any():
            warnings.append("the stroke touches the edge of its cell or image and may be cut")
        exemplar_id = f"{stem}-{number:02d}"
        record = {
            "id": exemplar_id,
            "pipeline_version": __version__,
            "source": {
                "capture": stem,
                "file": meta.get("source"),
                "sha256": meta.get("source_sha256"),
                "mode": meta.get("mode"),
            },
            "cell": cell,
            "bbox_px": [int(x0), int(y0), int(x1), int(y1)],
            "size_px": [int(x1 - x0), int(y1 - y0)],
            "px_per_mm": ppm,
            "paper": {"Y": round(float(np.median(Y_paper[crop])), 6)},
            "matte": {"kind": matte, "D_full": round(D_full, 6), "noise_floor": round(floor, 6)},
            "pieces": len(members),
            "area_px": int(touches.sum()),
            "warnings": warnings,
        }
        exemplars.append(
            MaskedExemplar(
                exemplar_id,
                rgb=np.ascontiguousarray(rgb[crop]),
                alpha=alpha[crop] * (reach > 0),
                lightness_L=lightness[crop],
                mask=touches,
                record=record,
            )
        )
    overview = _overview(rgb, labels, [(g[0], regions[g[2][0]].centroid) for g in groups])
    return MaskedCapture(exemplars, overview, notes)


def _overview(
    rgb: np.ndarray, labels: np.ndarray, numbers: list[tuple[int, tuple[float, float]]]
) -> np.ndarray:
    """8-bit picture of the capture with every exemplar's outline and number (at its centroid)."""
    scale = min(1.0, 900.0 / max(rgb.shape[:2]))
    small = np.ascontiguousarray(
        to_srgb8(cv2.resize(rgb, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA))
    )
    edges = cv2.resize(
        (labels > 0).astype(np.uint8),
        (small.shape[1], small.shape[0]),
        interpolation=cv2.INTER_NEAREST,
    )
    contours, _ = cv2.findContours(edges, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(small, contours, -1, (230, 30, 30), 1)
    for number, (cx, cy) in numbers:
        cv2.putText(
            small,
            f"{number:02d}",
            (int(cx * scale), int(cy * scale)),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.5,
            (20, 20, 200),
            1,
            cv2.LINE_AA,
        )
    return small


def write_exemplar(out_dir: Path, exemplar: MaskedExemplar) -> Path:
    """Write one exemplar's folder atomically (all files appear together or not at all)."""
    target = Path(out_dir) / exemplar.exemplar_id
    with atomic_dir(target) as tmp:
        write_png(tmp / "mask.png", exemplar.mask.astype(np.uint8) * 255)
        write_png(tmp / "alpha.png", np.round(exemplar.alpha * 65535).astype(np.uint16))
        write_png(
            tmp / "lightness.png",
            np.round(np.clip(exemplar.lightness_L / 100.0, 0, 1) * 65535).astype(np.uint16),
        )
        rgba = np.concatenate([exemplar.rgb, exemplar.alpha[..., None]], axis=2)
        write_exr(tmp / "rgba.exr", rgba, {"exemplar:id": exemplar.exemplar_id})
        write_json_atomic(tmp / "exemplar.json", exemplar.record)
    return target


def exemplar_tile(exemplar: MaskedExemplar, size: int = 220) -> np.ndarray:
    """Contact-sheet tile: the lightness with the mask outline (red) and alpha (blue tint)."""
    grey = np.round(np.clip(exemplar.lightness_L / 100.0, 0, 1) * 255).astype(np.uint8)
    tile = np.dstack(
        [grey, grey, np.maximum(grey, np.round(exemplar.alpha * 120).astype(np.uint8))]
    )
    contours, _ = cv2.findContours(
        exemplar.mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE
    )
    tile = np.ascontiguousarray(tile)
    cv2.drawContours(tile, contours, -1, (230, 30, 30), 2)
    return thumbnail(tile, size)


def read_decoded(path: Path) -> tuple[np.ndarray, dict, str]:
    """A decoded capture (``<stem>.exr`` and ``<stem>.json`` beside it)."""
    path = Path(path)
    record = path.with_suffix(".json")
    if not record.is_file():
        raise InputError(path, f"no decode record {record.name} beside it", "re-run decode")
    try:
        pixels, _ = read_image(path)
    except OSError as exc:
        raise InputError(path, f"unreadable decoded image ({exc})", "re-run decode") from exc
    return pixels, json.loads(record.read_text()), path.stem


def mask_one(
    path: Path, out_dir: Path, params: dict, matte: str, px_per_mm: float | None
) -> ItemResult:
    """Mask one decoded capture and write its exemplars: its lines to report, the
    capture's overview as ``tile`` and one tile per exemplar as ``parts``."""
    image, meta, stem = read_decoded(path)
    if px_per_mm:
        meta["px_per_mm"] = px_per_mm
    masked = mask_capture(image, meta, stem, params, matte)
    messages = [f"note: {note}" for note in masked.notes]
    parts = []
    for exemplar in masked.exemplars:
        messages += [f"warning: {exemplar.exemplar_id}: {m}" for m in exemplar.record["warnings"]]
        write_exemplar(out_dir, exemplar)
        parts.append((exemplar_tile(exemplar), [exemplar.exemplar_id[-24:]]))
    return ItemResult("done", messages, (masked.overview, [stem]), tuple(parts))


def run_mask(
    inputs: list[Path], out_dir: Path, params: dict, matte: str, px_per_mm: float | None = None
) -> int:
    """Mask every decoded capture in worker processes; one line per failure, the others go
    on; exit status."""
    sweep_stopped_run(out_dir, "mask")
    failed, tiles, overviews = 0, [], []
    work = partial(mask_one, out_dir=out_dir, params=params, matte=matte, px_per_mm=px_per_mm)
    for result in isolated_map(work, inputs, desc="mask", unit="capture", out_dir=out_dir):
        for message in result.messages:
            report(message)
        if result.outcome == "failed":
            failed += 1
            continue
        overviews.append(result.tile)
        tiles += result.parts
    if tiles:
        write_png(out_dir / "contact_sheet.png", contact_sheet(tiles, columns=6))
        write_png(out_dir / "captures.png", contact_sheet(overviews, columns=2))
    print(
        f"masked {len(tiles)} exemplars from {len(inputs) - failed} of {len(inputs)} captures "
        f"into {out_dir}",
        file=sys.stderr,
    )
    return 2 if failed else 0
