"""Evaluate the mask stage against the simulator's truth masks and coverage (docs/architecture.md
§0, ground truth).

For each exemplar whose capture has a ``<stem>.truth.json``: the true mask and alpha of its
cell are placed in rectified px (the truth's ``origin_px``) and compared with the exemplar's
``mask.png`` and ``alpha.png`` over the union of both bounding boxes:

- ``iou``: intersection over union of the binary masks;
- ``alpha_mae_inside``: mean |alpha - true coverage| over the true mask;
- ``alpha_mae_inside_smoothed``: the same after smoothing both by a Gaussian of σ = 1 px:
  the simulated camera samples the sheet at about 10 px/mm through a Bayer mosaic, so
  detail at the 1-px scale of the truth (single bristle streaks) is not in the capture.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy import ndimage

from pipeline.image_io import read_grey


def _paste(canvas_shape: tuple[int, int], image: np.ndarray, y: int, x: int) -> np.ndarray:
    out = np.zeros(canvas_shape, np.float32)
    out[y : y + image.shape[0], x : x + image.shape[1]] = image
    return out


def true_exemplar(truth_dir: Path, record: dict) -> dict | None:
    """The truth entry (plus its folder) of a masked exemplar, or None when not simulated."""
    stem = record["source"]["capture"]
    truth_path = Path(truth_dir) / f"{stem}.truth.json"
    if not truth_path.is_file() or record.get("cell") is None:
        return None
    truth = json.loads(truth_path.read_text())
    for entry in truth["exemplars"]:
        if entry["cell"] == record["cell"]:
            return {**entry, "truth_dir": str(truth_dir), "kind": truth["kind"]}
    return None


def visible_true_spine(entry: dict, record: dict) -> np.ndarray:
    """The true spine of a masked exemplar in its px, trimmed to where paint is.

    ``entry`` is :func:`true_exemplar`'s answer, ``record`` the exemplar's
    ``exemplar.json``. The brush path runs on past the painted region where the stroke
    lifts off; only the part over the true mask is what an annotator can click.
    """
    true_mask = read_grey(Path(entry["truth_dir"]) / entry["mask"]) >= 0.5
    spine = np.array(entry["spine_rect_px"])
    local = np.clip(np.round(spine - entry["origin_px"]).astype(int), 0, None)
    local = np.minimum(local, np.array(true_mask.shape[::-1]) - 1)
    painted = np.nonzero(true_mask[local[:, 1], local[:, 0]])[0]
    return (spine - record["bbox_px"][:2])[painted[0] : painted[-1] + 1]


def evaluate_exemplar(exemplar_dir: Path, truth_dir: Path) -> dict | None:
    """IoU and alpha error of one masked exemplar, or None without truth."""
    record = json.loads((Path(exemplar_dir) / "exemplar.json").read_text())
    entry = true_exemplar(truth_dir, record)
    if entry is None:
        return None
    true_mask = read_grey(Path(truth_dir) / entry["mask"]) >= 0.5
    true_alpha = read_grey(Path(truth_dir) / entry["alpha"])
    mask = read_grey(Path(exemplar_dir) / "mask.png") >= 0.5
    alpha = read_grey(Path(exemplar_dir) / "alpha.png")
    ox, oy = entry["origin_px"]
    x0, y0 = record["bbox_px"][:2]
    left, top = min(ox, x0), min(oy, y0)
    right = max(ox + true_mask.shape[1], x0 + mask.shape[1])
    bottom = max(oy + true_mask.shape[0], y0 + mask.shape[0])
    shape = (bottom - top, right - left)
    t_mask = _paste(shape, true_mask, oy - top, ox - left) > 0.5
    t_alpha = _paste(shape, true_alpha, oy - top, ox - left)
    o_mask = _paste(shape, mask, y0 - top, x0 - left) > 0.5
    o_alpha = _paste(shape, alpha, y0 - top, x0 - left)
    union = (t_mask | o_mask).sum()
    return {
        "id": record["id"],
        "medium": entry.get("medium"),
        "iou": float((t_mask & o_mask).sum() / max(union, 1)),
        "alpha_mae_inside": float(np.abs(o_alpha - t_alpha)[t_mask].mean()),
        "alpha_mae_inside_smoothed": float(
            np.abs(ndimage.gaussian_filter(o_alpha, 1.0) - ndimage.gaussian_filter(t_alpha, 1.0))[
                t_mask
            ].mean()
        ),
    }


def evaluate_mask(mask_dir: Path, truth_dir: Path) -> list[dict]:
    """:func:`evaluate_exemplar` for every exemplar folder with truth."""
    results = []
    for folder in sorted(Path(mask_dir).iterdir()):
        if (folder / "exemplar.json").is_file():
            result = evaluate_exemplar(folder, truth_dir)
            if result is not None:
                results.append(result)
    return results
