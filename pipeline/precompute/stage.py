"""The ``precompute`` stage: SDF, pyramids, orientation, neighbourhoods, features (§4.4, §3.6.1).

Reads ``<mask dir>/<id>/`` and ``<vector dir>/<id>/``; writes ``<out>/<id>/``:

- ``arrays.npz`` (deterministic bytes, numpy alone reads it): ``lightness`` (uint16, L*/100
  × 65535), ``alpha`` (uint16), ``mask`` (uint8), ``uv`` (float16, NaN outside),
  ``samples_x``/``samples_l``/``samples_r`` (float32, px), ``u``, ``features`` (n × 32),
  ``orientation`` (float16 H × W × 2), per level k = 0, 1, 2: ``lightness_k`` (float16),
  ``pixels_k`` (int32 N × 2 stroke pixels) and ``neighbourhoods_k`` (uint8 N × 25), and
  with the SDF switched on ``sdf_k`` (float16, px of that level);
- ``precompute.json``: shapes, the params, and the sha256 of everything it was built from.

An exemplar whose inputs and params hash to the recorded value is left untouched, so after
one annotation changes only that exemplar is rebuilt (docs/architecture.md §0, reproducible;
the DVC output is ``persist``-ed for this).
"""

from __future__ import annotations

import json
import sys
from functools import partial
from pathlib import Path

import cv2
import numpy as np

from pipeline import __version__
from pipeline.atomic import atomic_dir, remove_stale_dirs, write_json_atomic, write_npz_atomic
from pipeline.errors import InputError
from pipeline.image_io import read_grey, read_image
from pipeline.inputs import inputs_sha256
from pipeline.library.features import matching_features
from pipeline.parallel import ItemResult, run_items
from pipeline.precompute.fields import (
    gaussian_pyramid,
    orientation_field,
    oriented_neighbourhoods,
    signed_distance,
)
from pipeline.progress import report, sweep_stopped_run

MASK_INPUTS = ("lightness.png", "alpha.png", "mask.png", "exemplar.json")
VECTOR_INPUTS = ("vector.json", "uv.exr")


def _read_16bit(path: Path) -> np.ndarray:
    """A 16-bit PNG of the mask stage back as its uint16 values."""
    try:
        return np.round(read_grey(path) * 65535.0).astype(np.uint16)
    except OSError as exc:
        raise InputError(path, "missing or unreadable", "re-run the mask stage") from exc


def precompute_exemplar(
    lightness16: np.ndarray,
    alpha16: np.ndarray,
    mask: np.ndarray,
    uv: np.ndarray,
    vector: dict,
    sdf: bool,
    levels: int = 3,
    radius: int = 2,
) -> dict[str, np.ndarray]:
    """Every array of one exemplar's precompute (pure function)."""
    samples = np.array(vector["spine"], np.float64)
    left = np.array([s["l"] for s in vector["samples"]], np.float64)
    right = np.array([s["r"] for s in vector["samples"]], np.float64)
    lightness = lightness16.astype(np.float32) / 65535.0
    region = uv[..., 2] > 0.5
    arrays: dict[str, np.ndarray] = {
        "lightness": lightness16,
        "alpha": alpha16,
        "mask": mask.astype(np.uint8),
        "uv": np.where(region[..., None], uv[..., :2], np.nan).astype(np.float16),
        "samples_x": samples.astype(np.float32),
        "samples_l": left.astype(np.float32),
        "samples_r": right.astype(np.float32),
        "u": np.array(vector["u"], np.float32),
        "features": matching_features(samples, left, right).astype(np.float32),
    }
    orientation = orientation_field(samples, left, right, mask.shape)
    arrays["orientation"] = orientation.astype(np.float16)
    pyramid = gaussian_pyramid(lightness, levels)
    sdf_levels = (
        [
            d / 2**k
            for k, d in enumerate(
                gaussian_pyramid(signed_distance(np.where(mask, alpha16 / 65535.0, 0.0)), levels)
            )
        ]
        if sdf
        else None
    )
    for k, level in enumerate(pyramid):
        h, w = level.shape
        region_k = cv2.resize(region.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST)
        o_k = cv2.resize(orientation, (w, h), interpolation=cv2.INTER_AREA)
        o_k /= np.maximum(np.linalg.norm(o_k, axis=-1, keepdims=True), 1e-12)
        ys, xs = np.nonzero(region_k)
        pixels = np.stack([xs, ys], axis=1).astype(np.int32)
        source = sdf_levels[k] if sdf_levels is not None else level
        neighbourhoods = oriented_neighbourhoods(source, o_k, pixels, radius)
        arrays[f"lightness_{k}"] = level.astype(np.float16)
        arrays[f"pixels_{k}"] = pixels
        if sdf_levels is not None:
            arrays[f"sdf_{k}"] = sdf_levels[k].astype(np.float16)
            # SDF neighbourhoods are stored in px, clipped to ±12.7 and scaled to int8-ish.
            arrays[f"neighbourhoods_{k}"] = np.clip(neighbourhoods * 10, -127, 127).astype(np.int8)
        else:
            arrays[f"neighbourhoods_{k}"] = np.round(np.clip(neighbourhoods, 0, 1) * 255).astype(
                np.uint8
            )
    return arrays


def precompute_one(folder: Path, mask_dir: Path, out_dir: Path, settings: dict) -> ItemResult:
    """Precompute one vectorised exemplar into ``out_dir`` (skipped when unchanged)."""
    exemplar_id = folder.name
    mask_folder = Path(mask_dir) / exemplar_id
    try:
        files = [mask_folder / n for n in MASK_INPUTS] + [folder / n for n in VECTOR_INPUTS]
        for f in files:
            if not f.is_file():
                raise InputError(f, "missing", "re-run the mask and vectorize stages")
        digest = inputs_sha256(files, settings)
        record_path = out_dir / exemplar_id / "precompute.json"
        if record_path.is_file() and json.loads(record_path.read_text()).get("inputs_sha256") == (
            digest
        ):
            return ItemResult("unchanged")
        vector = json.loads((folder / "vector.json").read_text())
        uv, _ = read_image(folder / "uv.exr")
        arrays = precompute_exemplar(
            _read_16bit(mask_folder / "lightness.png"),
            _read_16bit(mask_folder / "alpha.png"),
            _read_16bit(mask_folder / "mask.png") > 0,
            uv,
            vector,
            settings["sdf"],
            int(settings["levels"]),
            int(settings["neighbourhood_radius"]),
        )
    except InputError as exc:
        return ItemResult("failed", [f"error: {exc}"])
    with atomic_dir(out_dir / exemplar_id) as tmp:
        write_npz_atomic(tmp / "arrays.npz", arrays)
        write_json_atomic(
            tmp / "precompute.json",
            {
                "id": exemplar_id,
                "inputs_sha256": digest,
                "params": settings,
                "pipeline_version": __version__,
                "shapes": {k: list(v.shape) for k, v in sorted(arrays.items())},
            },
        )
    return ItemResult("done")


def run_precompute(
    mask_dir: Path, vector_dir: Path, out_dir: Path, params: dict, sdf: bool = False
) -> int:
    """Precompute every vectorised exemplar, on every core; unchanged ones are skipped."""
    folders = sorted(p.parent for p in Path(vector_dir).glob("*/vector.json"))
    sweep_stopped_run(out_dir, "precompute")
    for stale in remove_stale_dirs(out_dir, {f.name for f in folders}):
        report(f"note: {stale}: no longer vectorised, removed")
    work = partial(
        precompute_one, mask_dir=mask_dir, out_dir=out_dir, settings={**params, "sdf": sdf}
    )
    outcomes, _ = run_items(work, folders, desc="precompute", unit="exemplar", out_dir=out_dir)
    built, skipped, failed = (outcomes[k] for k in ("done", "unchanged", "failed"))
    print(
        f"precomputed {built} exemplars ({skipped} unchanged, {failed} failed) into {out_dir}",
        file=sys.stderr,
    )
    return 2 if failed else 0
