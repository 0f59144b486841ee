"""Evaluate smear interaction exemplars against the simulator's truth (docs/architecture.md §0).

Per pair: Ω IoU and Ψ IoU against the true regions — Ω = F ∩ B of the true masks, Ψ the
components of F \\ Ω beyond Ω along the true brush direction — and the smearing operator's
mean absolute error against the true share of background paint inside the true Π.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from pipeline.image_io import read_grey


def _crop(image: np.ndarray, origin: tuple[int, int], shape: tuple[int, int]) -> np.ndarray:
    x, y = origin
    out = np.zeros(shape, image.dtype)
    part = image[y : y + shape[0], x : x + shape[1]]
    out[: part.shape[0], : part.shape[1]] = part
    return out


def true_regions(truth_dir: Path, pair: dict, origin: tuple[int, int], shape: tuple[int, int]):
    """True F, Ω, Ψ and share in an exemplar's crop (its origin in rectified px)."""
    offset = (origin[0] - pair["origin_px"][0], origin[1] - pair["origin_px"][1])
    masks = {k: read_grey(Path(truth_dir) / v) for k, v in pair["masks"].items()}
    F = _crop(masks["foreground"] >= 0.5, offset, shape)
    B = _crop(masks["background"] >= 0.5, offset, shape)
    share = _crop(masks["share"], offset, shape)
    omega = F & B
    spine = np.array(pair["foreground_spine_rect_px"]) - np.array(origin)
    ys, xs = np.nonzero(F)
    u = np.full(shape, np.nan)
    u[ys, xs] = cKDTree(spine).query(np.stack([xs, ys], axis=1))[1] / (len(spine) - 1)
    psi = np.zeros(shape, bool)
    labels, n = ndimage.label(F & ~omega)
    u_omega = float(np.nanmean(u[omega])) if omega.any() else np.inf
    for k in range(1, n + 1):
        part = labels == k
        if np.nanmean(u[part]) > u_omega:
            psi |= part
    return F, omega, psi, share


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


def evaluate_pair(exemplar_dir: Path, truth_dir: Path) -> dict:
    """Ω and Ψ IoU and operator MAE (inside the true Π) of one extracted pair."""
    record = json.loads((Path(exemplar_dir) / "interaction.json").read_text())
    truth = json.loads((Path(truth_dir) / f"{record['source']['capture']}.truth.json").read_text())
    pair = next(p for p in truth["pairs"] if p["cell"] == record["cell"])
    with np.load(Path(exemplar_dir) / "arrays.npz") as npz:
        arrays = {k: npz[k] for k in npz.files}
    shape = arrays["omega"].shape
    _, omega, psi, share = true_regions(truth_dir, pair, tuple(record["origin_px"]), shape)
    pi = omega | psi
    operator = arrays["operator"].astype(np.float64)
    return {
        "id": record["id"],
        "wet": pair["wet"],
        "angle_deg": pair["angle_deg"],
        "omega_iou": _iou(arrays["omega"].astype(bool), omega),
        "psi_iou": _iou(arrays["psi"].astype(bool), psi),
        "operator_mae": float(np.abs(operator - share)[pi].mean()),
    }
