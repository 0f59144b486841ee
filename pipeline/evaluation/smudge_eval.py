"""Evaluate smudge exemplars against the simulator's truth (docs/architecture.md §0, ground truth).

- registration: the estimated before → after homography against the true one (from the
  two captures' true sheet homographies), as the largest error at the frame's corners;
- smudging operator: mean absolute error against the true moved pigment, over the pixels
  where either moved more than 0.02 (elsewhere both are 0 and would only dilute it).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pipeline.geometry import apply_homography
from pipeline.image_io import read_grey


def registration_error(registration: dict, truth_before: dict, truth_after: dict) -> float:
    """Largest corner error (px) of the estimated before → after homography."""
    true = np.array(truth_after["homography_mm_to_capture"]) @ np.linalg.inv(
        np.array(truth_before["homography_mm_to_capture"])
    )
    w, h = truth_before["capture_size"]
    corners = np.array([[0, 0], [w, 0], [w, h], [0, h]], np.float64)
    ours = apply_homography(np.array(registration["H"]), corners)
    return float(np.linalg.norm(ours - apply_homography(true, corners), axis=1).max())


def operator_error(exemplar_dir: Path, truth_dir: Path, truth_before: dict) -> float:
    """MAE of the smudging operator against the true moved pigment."""
    record = json.loads((Path(exemplar_dir) / "smudge.json").read_text())
    pair = next(p for p in truth_before["pairs"] if p["cell"] == record["cell"])
    with np.load(Path(exemplar_dir) / "arrays.npz") as npz:
        ours = npz["operator"].astype(np.float64)
    moved_after = json.loads(
        (Path(truth_dir) / record["after"].replace(".dng", ".truth.json")).read_text()
    )
    truth_pair = next(p for p in moved_after["pairs"] if p["cell"] == record["cell"])
    true = 2.0 * read_grey(Path(truth_dir) / truth_pair["masks"]["moved"]) - 1.0
    dx = record["origin_px"][0] - pair["origin_px"][0]
    dy = record["origin_px"][1] - pair["origin_px"][1]
    true = true[dy : dy + ours.shape[0], dx : dx + ours.shape[1]]
    ours = ours[: true.shape[0], : true.shape[1]]
    region = (np.abs(true) > 0.02) | (np.abs(ours) > 0.02)
    return float(np.abs(ours - true)[region].mean())
