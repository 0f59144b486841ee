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
from pathlib import Path

import cv2
import numpy as np
from scipy import ndimage

from pipeline import __version__
from pipeline.atomic import atomic_dir, write_json_atomic, write_npz_atomic
from pipeline.capture.sheet import rect_to_px_slices, render_ink, sheet_layout
from pipeline.colorimetry.cielab import XYZ_to_Lab, f_lab
from pipeline.contact_sheet import finish_stage, thumbnail
from pipeline.decode.calibration import REC709_TO_XYZ
from pipeline.errors import InputError
from pipeline.image_io import read_image, to_srgb8, write_png
from pipeline.interactions.region import (
    POLYLINE_NAMES,
    RegionError,
    key_points,
    overlap_region,
    trailing_region,
)
from pipeline.interactions.separate import SeparationError, separate
from pipeline.progress import progress, report
from pipeline.vectorize.stage import Vectorized, VectorizeError, vectorize_exemplar

POLYLINE_COLOURS = [
    (255, 60, 60), (255, 160, 0), (255, 255, 0), (0, 200, 255),
    (60, 120, 255), (200, 0, 255), (255, 0, 140), (0, 255, 120),
]  # fmt: skip


CUT_REACH_PX = 3.0
"""B's pixels this close to F are where F cuts B; their hull spans B's hidden part."""


class InteractionError(InputError):
    """A pair cell or capture the stage cannot turn into an interaction exemplar."""


def lightness_of(rgb: np.ndarray) -> np.ndarray:
    """L* relative to the cell's paper (its median luminance)."""
    Y = rgb @ REC709_TO_XYZ[1]
    return 116.0 * f_lab(np.clip(Y / max(float(np.median(Y)), 1e-6), 0, None)) - 16.0


def _flipped(v: Vectorized) -> Vectorized:
    """The same stroke parameterised from its other end (u → 1 − u, v → −v)."""
    return Vectorized(
        v.spine,
        v.samples[::-1],
        v.right[::-1],
        v.left[::-1],
        v.outline,
        np.stack([1.0 - v.uv[..., 0], -v.uv[..., 1]], axis=-1),
        v.region,
        (v.endpoints[1], v.endpoints[0]),
        v.endpoint_source,
    )


def _u_of_samples(samples: np.ndarray) -> np.ndarray:
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(samples, axis=0), axis=1))])
    return s / max(s[-1], 1e-9)


def _vector_json(v: Vectorized) -> dict:
    r = lambda a: np.round(np.asarray(a, float), 3).tolist()  # noqa: E731
    return {
        "spine": r(v.samples),
        "left": r(v.left),
        "right": r(v.right),
        "u": r(_u_of_samples(v.samples)),
    }


def _paint_Lab(paper_rgb: np.ndarray, absorbance: np.ndarray) -> list[float]:
    rgb = paper_rgb * np.exp(-absorbance)
    return np.round(XYZ_to_Lab(rgb @ REC709_TO_XYZ.T, REC709_TO_XYZ.sum(axis=1)), 3).tolist()


def write_pair(folder: Path, arrays: dict, record_name: str, record: dict, picture) -> None:
    """One interaction exemplar's folder, atomically: ``arrays.npz``, its JSON, ``contact.png``."""
    with atomic_dir(folder) as tmp:
        write_npz_atomic(tmp / "arrays.npz", arrays)
        write_json_atomic(tmp / record_name, record)
        write_png(tmp / "contact.png", picture)


def extract_smear(rgb: np.ndarray, ignore: np.ndarray, params: dict, where: str) -> dict:
    """Masks, operator, key points and vectors of one smear cell.

    Raises
    ------
    InteractionError
        One paint colour, too little paint, no overlap, or an overlap that does not cross.
    """
    min_px = int(params["min_piece_px"])
    try:
        sep = separate(rgb, ignore, min_px)
        L = lightness_of(rgb)
        fg = vectorize_exemplar(L, np.clip(sep.amount, 0, 1), sep.foreground, None, params, where)
        omega = overlap_region(sep.foreground, sep.background_visible, CUT_REACH_PX)
    except (SeparationError, RegionError, VectorizeError) as exc:
        raise InteractionError(
            where, str(exc), "check the pair: two colours, F crossing B"
        ) from exc
    try:
        bg = vectorize_exemplar(
            L, np.clip(sep.amount, 0, 1), sep.background_visible | omega, None, params, where
        )
        bg_json = _vector_json(bg)
    except VectorizeError as exc:
        bg_json = {"error": str(exc)}
    u = np.where(sep.foreground, fg.uv[..., 0], np.nan)
    # The brush moved towards the side the background paint was dragged to.
    before = trailing_region(sep.foreground, omega, 1.0 - np.nan_to_num(u, nan=0.5))
    after = trailing_region(sep.foreground, omega, np.nan_to_num(u, nan=0.5))
    # Compared inside F (its antialiased edge over paper reads as a mixture), by medians.
    core = ndimage.binary_erosion(sep.foreground, iterations=3)
    share_before = float(np.median(sep.share[before & core])) if (before & core).any() else 0.0
    share_after = float(np.median(sep.share[after & core])) if (after & core).any() else 0.0
    if share_before > share_after:
        fg = _flipped(fg)
        u = np.where(sep.foreground, fg.uv[..., 0], np.nan)
    psi = trailing_region(sep.foreground, omega, np.nan_to_num(u, nan=0.5))
    u_samples = _u_of_samples(fg.samples)
    try:
        keys = key_points(
            omega, sep.foreground, fg.uv, fg.samples, fg.left, fg.right, u_samples, psi
        )
    except RegionError as exc:
        raise InteractionError(where, str(exc), "cross the background stroke fully") from exc
    p = keys.points
    uv_at = lambda q: float(fg.uv[round(q[1]), round(q[0]), 0])  # noqa: E731
    du = lambda a, b: abs(uv_at(p[a]) - uv_at(p[b]))  # noqa: E731
    L_omega = (du("p1", "p3") + du("p5", "p6") + du("p2", "p4")) / 3
    L_psi = (du("p7", "p3") + du("p7", "p6") + du("p7", "p4")) / 3
    paper = np.median(rgb[~ignore], axis=0)
    operator = np.where(omega | psi, sep.share, 0.0)
    return {
        "arrays": {
            "operator": operator.astype(np.float16),
            "foreground": sep.foreground.astype(np.uint8),
            "background": (sep.background_visible | omega).astype(np.uint8),
            "omega": omega.astype(np.uint8),
            "psi": psi.astype(np.uint8),
            "u": np.where(sep.foreground, fg.uv[..., 0], np.nan).astype(np.float16),
            "v": np.where(sep.foreground, fg.uv[..., 1], np.nan).astype(np.float16),
        },
        "record": {
            "key_points": p,
            "polylines": {k: np.round(keys.polylines[k], 3).tolist() for k in POLYLINE_NAMES},
            "polyline_order": list(POLYLINE_NAMES),
            "foreground": _vector_json(fg),
            "background": bg_json,
            "paints_lab": {
                "foreground": _paint_Lab(paper, sep.a_fg),
                "background": _paint_Lab(paper, sep.a_bg),
            },
            "trailing_ratio": round(L_psi / max(L_omega, 1e-6), 4),
            "omega_px": int(omega.sum()),
            "psi_px": int(psi.sum()),
            "operator_mean_in_pi": round(float(sep.share[omega | psi].mean()), 4),
        },
    }


def contact_picture(rgb: np.ndarray, result: dict) -> np.ndarray:
    """The cell with Ω (green) and Ψ (yellow) tinted, the polylines, and the operator."""
    photo = to_srgb8(np.clip(rgb, 0, 1)).astype(np.float32)
    a = result["arrays"]
    for mask, tint in ((a["omega"], (0, 220, 0)), (a["psi"], (255, 230, 0))):
        on = mask.astype(bool)
        photo[on] = 0.55 * photo[on] + 0.45 * np.array(tint)
    photo = np.ascontiguousarray(np.round(photo).astype(np.uint8))
    for name, colour in zip(POLYLINE_NAMES, POLYLINE_COLOURS, strict=True):
        pts = np.round(np.array(result["record"]["polylines"][name])).astype(np.int32)
        cv2.polylines(photo, [pts.reshape(-1, 1, 2)], False, colour, 2)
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


def run_interactions(inputs: list[Path], out_dir: Path, params: dict, inset_mm: float) -> int:
    """Every smear cell of every capture; one line per failure; exit status."""
    out_dir.mkdir(parents=True, exist_ok=True)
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
        for number, window, rgb, ink in progress(cells, desc=Path(path).stem, unit="pair"):
            total += 1
            exemplar_id = f"{Path(path).stem}-{number:02d}"
            try:
                result = extract_smear(rgb, ink, params, f"{path} cell {number}")
            except InteractionError as exc:
                report(f"error: {exc}")
                failed += 1
                continue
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
            write_pair(out_dir / exemplar_id, result["arrays"], "interaction.json", record, picture)
            tiles.append((thumbnail(picture, 360), [exemplar_id[-28:]]))
    return finish_stage(
        out_dir,
        tiles,
        f"interactions: {len(tiles)} of {total} pairs extracted into {out_dir}",
        failed,
    )
