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
from pathlib import Path

import cv2
import numpy as np

from pipeline import __version__
from pipeline.atomic import write_json_atomic
from pipeline.capture.sheet import mm_to_px_matrix, rect_to_px_slices, sheet_layout
from pipeline.contact_sheet import finish_stage, thumbnail
from pipeline.decode.raw_input import read_linear
from pipeline.errors import InputError
from pipeline.image_io import to_srgb8
from pipeline.interactions.registration import (
    MIN_PAINT_IOU,
    RegistrationError,
    cells_mask,
    grey8,
    paint_agreement,
    register,
)
from pipeline.interactions.stage import write_pair
from pipeline.progress import progress, report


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
    A = -np.log(np.clip(rgb / np.maximum(paper, 1e-6), 1e-3, None))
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
        d0, paint = density(rect_before[window])
        d1, _ = density(rect_after[window], paint)
        arrays = {
            "before": d0.astype(np.float16),
            "after": d1.astype(np.float16),
            "operator": (d1 - d0).astype(np.float16),
        }
        out.append((k + 1, window, arrays, rect_before[window]))
    return record, out


def _picture(rgb: np.ndarray, arrays: dict) -> np.ndarray:
    op = arrays["operator"].astype(np.float32)
    heat = np.zeros((*op.shape, 3), np.uint8)
    heat[..., 0] = np.round(np.clip(op, 0, 1) * 255)  # pigment arrived: red
    heat[..., 2] = np.round(np.clip(-op, 0, 1) * 255)  # pigment taken: blue
    return np.hstack([to_srgb8(np.clip(rgb / np.percentile(rgb, 99), 0, 1)), heat])


def run_smudges(
    pairs: list[tuple[Path, Path]], decoded: Path, out_dir: Path, ppm: float, inset_mm: float
) -> int:
    """Every before/after pair; one line per failure; exit status."""
    out_dir.mkdir(parents=True, exist_ok=True)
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
        for number, window, arrays, rgb in cells:
            exemplar_id = f"{stem}-{number:02d}"
            picture = _picture(rgb, arrays)
            write_pair(
                out_dir / exemplar_id,
                arrays,
                "smudge.json",
                {
                    "id": exemplar_id,
                    "kind": "smudge",
                    "pipeline_version": __version__,
                    "cell": number,
                    "origin_px": [int(window[1].start), int(window[0].start)],
                    "px_per_mm": ppm,
                    "before": Path(before).name,
                    "after": Path(after).name,
                    "registration": record,
                },
                picture,
            )
            tiles.append((thumbnail(picture, 360), [exemplar_id[-28:]]))
    return finish_stage(
        out_dir,
        tiles,
        f"smudges: {len(pairs) - failed} of {len(pairs)} pairs into {out_dir}",
        failed,
    )
