"""Smudge pairs: register the before and after photos, then the smudging operator (§3.5.2).

``python -m pipeline smudges BEFORE.dng AFTER.dng --decoded DIR --out DIR`` (the before
photo decoded on the sheet in ``--decoded``) writes ``registration.json`` (the after → before
homography in capture px, inliers, residual, paint agreement) and per cell
``<stem>-NN/{arrays.npz, smudge.json, contact.png}``: the pigment density before and
after (absorbance projected on the paint's own, 1 = the full stroke) and the *smudging
operator*, the moved pigment ``D_after − D_before`` per pixel (cell-crop px, 10 px/mm).

Both photos are rectified through the before photo's sheet homography — the after photo
first mapped into the before photo by the registration — so the operator compares the
same sheet points whatever the camera did between the shots.
"""

from __future__ import annotations

import json
from functools import partial
from pathlib import Path

import cv2
import numpy as np
from scipy import ndimage

from pipeline import __version__
from pipeline.atomic import write_json_atomic
from pipeline.capture.sheet import mm_to_px_matrix, rect_to_px_slices, sheet_layout
from pipeline.contact_sheet import finish_stage
from pipeline.decode.raw_input import read_linear
from pipeline.errors import InputError
from pipeline.formats.annotation import Annotation
from pipeline.hashing import sha256_file
from pipeline.image_io import to_srgb8
from pipeline.interactions.exemplar import (
    attenuation_mask,
    background_vectors,
    interaction_region,
    lightness_of,
    region_arrays,
    region_overlay,
    region_record,
)
from pipeline.interactions.region import EmptyCell, RegionError, hull_mask, largest_piece
from pipeline.interactions.registration import (
    MIN_PAINT_IOU,
    RegistrationError,
    cells_mask,
    grey8,
    paint_agreement,
    register,
)
from pipeline.interactions.separate import log_ratio
from pipeline.interactions.stage import write_pair
from pipeline.parallel import ItemResult, run_items
from pipeline.progress import progress, report, sweep_stopped_run
from pipeline.vectorize.stage import VectorizeError

EMPTY_ABSORBANCE = 0.2
"""A cell whose darkest pixels absorb less than this (vs its paper) holds no paint."""
MOVED = 0.1
"""A pixel whose pigment density changed by more than this is part of the tool's trace."""


class SmudgeError(InputError):
    """A before/after pair that cannot be turned into smudge exemplars."""


def rectify(rgb: np.ndarray, mm_to_capture: np.ndarray, size_mm: tuple[float, float], ppm: float):
    """A photo resampled onto the sheet at ``ppm`` through a mm → capture homography."""
    size = (round(size_mm[0] * ppm), round(size_mm[1] * ppm))
    rect_to_capture = mm_to_capture @ np.linalg.inv(mm_to_px_matrix(ppm))
    return cv2.warpPerspective(
        rgb, rect_to_capture, size, flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
    )


def density(rgb: np.ndarray, paint: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Pigment density per pixel and the paint's absorbance (estimated when not given).

    Absorbance ``−log(rgb / paper)`` (paper: the cell's median) projected on the paint's
    own, so 1 is the full stroke and 0 the paper, in any exposure or white balance.
    """
    paper = np.median(rgb.reshape(-1, 3), axis=0)
    A = log_ratio(rgb, paper)
    if paint is None:
        norm = np.linalg.norm(A, axis=2)
        strong = norm >= np.percentile(norm, 97)
        paint = np.median(A[strong], axis=0)
    return np.clip(A @ paint / float(paint @ paint), 0.0, 1.5), paint


def extract_smudges(before: Path, after: Path, meta: dict, ppm: float, inset_mm: float):
    """Registration record and per-cell (number, window, arrays) of a before/after pair.

    Raises
    ------
    SmudgeError
        The photos do not register, or show different paint (another sheet).
    """
    first, second = read_linear(before), read_linear(after)
    try:
        reg = register(grey8(first.rgb), grey8(second.rgb))
    except RegistrationError as exc:
        raise SmudgeError(after, str(exc), "photograph the same sheet before and after") from exc
    sheet = sheet_layout(meta["sheet"]["paper"], meta["sheet"]["layout"])
    H = np.array(meta["sheet"]["homography_mm_to_capture"], np.float64)
    size = (sheet.width_mm, sheet.height_mm)
    rect_before = rectify(first.rgb, H, size, ppm)
    rect_after = rectify(second.rgb, reg.H @ H, size, ppm)
    cells = cells_mask(meta, mm_to_px_matrix(ppm), rect_before.shape[:2])
    agreement = paint_agreement(grey8(rect_before), grey8(rect_after), cells)
    record = {**reg.to_json(), "paint_iou": round(agreement, 4), "H_maps": "before px to after px"}
    if agreement < MIN_PAINT_IOU:
        raise SmudgeError(
            after,
            f"{reg.inliers} of {reg.matches} matches agree on the print, but the paint does "
            f"not (overlap {agreement:.2f} < {MIN_PAINT_IOU}): another sheet, not this one after "
            "the smudge",
            "pair each before photo with the after photo of the same sheet",
        )
    out = []
    for k, cell in enumerate(sheet.cells):
        window = rect_to_px_slices(cell, ppm, inset_mm)
        out.append((k + 1, window, rect_before[window], rect_after[window]))
    return record, out


def motion_ends(trace: np.ndarray, operator: np.ndarray, where: str) -> Annotation:
    """The tool's entry and exit on its trace: the trace's two ends along the motion.

    The tool moved from where it took pigment (operator < 0) to where it left it (> 0).
    """
    taken, left = np.argwhere(operator < -MOVED), np.argwhere(operator > MOVED)
    if len(taken) == 0 or len(left) == 0:
        raise SmudgeError(where, "no pigment was moved along the stroke", "smudge across it")
    d = left.mean(axis=0) - taken.mean(axis=0)
    d /= max(float(np.linalg.norm(d)), 1e-9)
    yx = np.argwhere(trace)
    rel = yx - yx.mean(axis=0)
    along, across = rel @ d, rel @ np.array([-d[1], d[0]])
    axis = np.abs(across) <= 2.0
    (y0, x0), (y1, x1) = yx[axis][np.argmin(along[axis])], yx[axis][np.argmax(along[axis])]
    return Annotation("trace", "smudge", start=(float(x0), float(y0)), end=(float(x1), float(y1)))


def smudge_exemplar(before_rgb: np.ndarray, after_rgb: np.ndarray, params: dict, where: str):
    """Densities, operator, regions and attenuation of one registered smudge cell (§3.5.2).

    F is the tool's trace — the convex hull of where pigment was taken or left (inside
    uniform paint the tool moves pigment onto pigment and leaves no trace); B is the
    stroke before the smudge, Ω = F ∩ B, Ψ the trace beyond B.

    Raises
    ------
    EmptyCell
        Neither paint nor a smudge in the cell.
    SmudgeError
        Nothing was moved in the cell, or the trace does not cross the stroke.
    """
    d0, paint = density(before_rgb)
    if float(np.linalg.norm(paint)) < EMPTY_ABSORBANCE:
        raise EmptyCell("the cell holds no paint")
    d1, _ = density(after_rgb, paint)
    operator = d1 - d0
    moved = ndimage.binary_opening(np.abs(operator) > MOVED, iterations=2)
    stroke = largest_piece(d0 >= 0.5)
    small = int(params["min_piece_px"])
    if stroke is None or stroke.sum() < small:
        if moved.sum() < small:
            raise EmptyCell("the cell holds no paint")
        raise SmudgeError(where, "no stroke before the smudge", "paint the stroke first")
    if moved.sum() < small:
        raise SmudgeError(where, "nothing was smudged here", "smudge across the stroke")
    trace = hull_mask(moved)
    omega = largest_piece(trace & stroke)
    if omega is None:
        raise SmudgeError(where, "the smudge does not touch the stroke", "smudge across it")
    # The trace is a mask without an edge in the photo: its own blur is what is vectorised.
    lightness = 100.0 - 60.0 * ndimage.gaussian_filter(trace.astype(np.float64), 2.0)
    try:
        region = interaction_region(
            lightness, trace.astype(np.float64), trace, omega, ~trace & stroke,
            np.clip(operator, 0.0, None), params, where, motion_ends(trace, operator, where),
        )  # fmt: skip
    except (RegionError, VectorizeError) as exc:
        raise SmudgeError(where, str(exc), "smudge across the stroke, from one side") from exc
    sigma = float(params["attenuation_mm"]) * float(params["px_per_mm"])
    arrays = {
        "before": d0.astype(np.float16),
        "after": d1.astype(np.float16),
        "operator": operator.astype(np.float16),
        "foreground": trace.astype(np.uint8),
        "background": stroke.astype(np.uint8),
        **region_arrays(region),
        "attenuation": attenuation_mask(region, sigma).astype(np.float16),
    }
    L = lightness_of(before_rgb)
    stroke_vectors = background_vectors(L, np.clip(d0, 0.0, 1.0), stroke, params, where)
    return arrays, {**region_record(region), "background": stroke_vectors}


def _picture(rgb: np.ndarray, arrays: dict, vectors: dict) -> np.ndarray:
    """Before photo with Ω, Ψ and the polylines; the operator; the attenuation mask."""
    photo = to_srgb8(np.clip(rgb / np.percentile(rgb, 99), 0, 1))
    op = arrays["operator"].astype(np.float32)
    heat = np.zeros((*op.shape, 3), np.uint8)
    heat[..., 0] = np.round(np.clip(op, 0, 1) * 255)  # pigment arrived: red
    heat[..., 2] = np.round(np.clip(-op, 0, 1) * 255)  # pigment taken: blue
    fade = np.round(arrays["attenuation"].astype(np.float32) * 255).astype(np.uint8)
    return np.hstack(
        [region_overlay(photo, arrays, vectors["polylines"]), heat, np.dstack([fade] * 3)]
    )


def smudge_one(
    cell: tuple, pair: tuple[Path, Path], context: dict, params: dict, out_dir: Path
) -> ItemResult:
    """Extract and write one cell of a registered before/after pair (``skipped`` when the
    cell is unpainted). ``context``: the pair's registration record and source files."""
    number, window, rgb, rgb_after = cell
    before, after = pair
    exemplar_id = f"{before.stem.removesuffix('-before')}-{number:02d}"
    try:
        arrays, vectors = smudge_exemplar(rgb, rgb_after, params, f"{before} cell {number}")
    except EmptyCell:
        return ItemResult("skipped")
    except SmudgeError as exc:
        return ItemResult("failed", [f"error: {exc}"])
    tile = write_pair(
        out_dir / exemplar_id,
        arrays,
        "smudge.json",
        {
            "id": exemplar_id,
            "kind": "smudge",
            "pipeline_version": __version__,
            "cell": number,
            "origin_px": [int(window[1].start), int(window[0].start)],
            "px_per_mm": float(params["px_per_mm"]),
            "before": before.name,
            "after": after.name,
            **context,
            **vectors,
        },
        _picture(rgb, arrays, vectors),
    )
    return ItemResult("done", tile=tile)


def run_smudges(pairs: list[tuple[Path, Path]], decoded: Path, out_dir: Path, params: dict) -> int:
    """Every before/after pair; one line per failure (a pair, or one cell); exit status.

    ``params``: the vectorize params plus ``px_per_mm``, ``cell_inset_mm`` and
    ``attenuation_mm``.
    """
    ppm, inset_mm = float(params["px_per_mm"]), float(params["cell_inset_mm"])
    sweep_stopped_run(out_dir, "smudges")
    failed, tiles = 0, []
    for before, after in progress(pairs, desc="smudges", unit="pair"):
        stem = Path(before).stem.removesuffix("-before")
        try:
            meta_path = Path(decoded) / f"{Path(before).stem}.json"
            if not meta_path.is_file():
                raise SmudgeError(meta_path, "no decode of the before photo", "run decode first")
            meta = json.loads(meta_path.read_text())
            if meta.get("mode") != "sheet" or meta["sheet"].get("layout") != "pairs":
                raise SmudgeError(before, "not decoded on the pairs sheet", "use the pairs sheet")
            record, cells = extract_smudges(Path(before), Path(after), meta, ppm, inset_mm)
        except (SmudgeError, InputError) as exc:
            report(f"error: {exc}")
            failed += 1
            continue
        write_json_atomic(out_dir / f"{stem}.registration.json", record)
        sources = [
            {"capture": Path(photo).stem, "file": Path(photo).name, "sha256": sha256_file(photo)}
            for photo in (before, after)
        ]
        work = partial(
            smudge_one,
            pair=(Path(before), Path(after)),
            context={"registration": record, "sources": sources},
            params=params,
            out_dir=out_dir,
        )
        outcomes, done = run_items(work, cells, desc=stem, unit="cell", out_dir=out_dir)
        failed += outcomes["failed"]
        tiles += done
    return finish_stage(
        out_dir,
        tiles,
        f"smudges: {len(tiles)} cells of {len(pairs)} before/after pairs into {out_dir}",
        failed,
    )
