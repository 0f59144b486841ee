"""Evaluate decoded captures against the simulator's truth (docs/architecture.md §0, ground truth).

``python -m pipeline eval decode --truth DIR --decoded DIR --json`` prints one JSON
object. Per capture:

- ``reprojection_rms_px``: RMS distance (capture px) between the true fiducial corners and
  where our homography puts the known marker corners;
- ``spine_position_error_px``: the true spines mapped from the capture through our
  rectification, against their true rectified positions (max over points; mean too);
- ``neutral_chroma_max``: C* of the neutral test ramp (never used for white balance);
- ``delta_e2000_mean`` / ``_max``: held-out test swatches against their true D65 Lab;
- ``delta_e2000_mean_limit`` / ``_max_limit``: the same for an oracle — the same correction
  model fitted on noise-free, perfectly white-balanced camera responses of the same
  reference patches; the physical limit of the camera under that light;
- ``linearity_r2_min``: R² of a proportional fit of decoded RGB to ramp reflectance.

Top level: the worst value of each metric over all captures, and ``captures``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pipeline.capture.sheet import mm_to_px, sheet_layout
from pipeline.colorimetry.colour_science import colour
from pipeline.colorimetry.correction import apply_correction, fit_correction
from pipeline.colorimetry.spectra import (
    XYZ_to_Lab_d65,
    camera_weights,
    flat_reflectance,
    xyz_weights_d65,
)
from pipeline.decode.calibration import (
    REC709_TO_XYZ,
    dng_matrix_correction,
    patch_mean,
)
from pipeline.decode.raw_input import dng_colour_matrix
from pipeline.geometry import apply_homography
from pipeline.image_io import read_image


def _delta_e(Lab_a: np.ndarray, Lab_b: np.ndarray) -> np.ndarray:
    return np.asarray(colour.delta_E(Lab_a, Lab_b, method="CIE 2000"))


def oracle_Lab(
    truth: dict, method: str, source: str, dng_path: Path, reflectances: np.ndarray
) -> np.ndarray:
    """D65 CIELAB an oracle decode gives surfaces of known reflectance ``(m, L)``.

    The oracle: noise-free, perfectly white-balanced camera responses, and the same colour
    correction model fitted on the same references (ColorChecker, or the DNG matrix) — the
    physical limit of the camera under that light.
    """
    weights = camera_weights(truth["camera"], truth["illuminant"])
    white = flat_reflectance(1.0) @ weights
    rgb = np.asarray(reflectances) @ weights / white
    if source == "colorchecker":
        cc = np.array([p["reflectance"] for p in truth["patches"] if p["role"] == "colorchecker"])
        correction = fit_correction(cc @ weights / white, cc @ xyz_weights_d65(), method)
    else:
        correction = dng_matrix_correction(dng_colour_matrix(dng_path), 1.0 / white)
    return XYZ_to_Lab_d65(apply_correction(correction, rgb))


def oracle_delta_e(truth: dict, method: str, source: str, dng_path: Path) -> np.ndarray:
    """ΔE2000 of the test swatches for the oracle of :func:`oracle_Lab`."""
    swatches = [p for p in truth["patches"] if p["role"] == "test_swatch"]
    Lab = oracle_Lab(truth, method, source, dng_path, [p["reflectance"] for p in swatches])
    return _delta_e(Lab, np.array([p["lab_d65"] for p in swatches]))


def evaluate_capture(truth_path: Path, decoded_dir: Path) -> dict:
    """All decode metrics of one simulated capture."""
    truth = json.loads(truth_path.read_text())
    stem = truth_path.name.removesuffix(".truth.json")
    meta = json.loads((decoded_dir / f"{stem}.json").read_text())
    image, _ = read_image(decoded_dir / f"{stem}.exr")
    ppm = float(meta["px_per_mm"])
    H = np.asarray(meta["sheet"]["homography_mm_to_capture"])
    sheet_corners = _marker_corners_mm(meta)
    true_corners = truth["fiducial_corners_capture_px"]
    err = np.concatenate(
        [
            np.linalg.norm(
                apply_homography(H, sheet_corners[mid]) - np.asarray(true_corners[mid]), axis=1
            )
            for mid in sheet_corners
            if mid in true_corners
        ]
    )
    spine_err = []
    scale = ppm / float(truth["truth_px_per_mm"])
    for exemplar in truth["exemplars"]:
        ours = mm_to_px(apply_homography(np.linalg.inv(H), exemplar["spine_capture_px"]), ppm)
        true = (np.asarray(exemplar["spine_rect_px"]) + 0.5) * scale - 0.5
        spine_err.append(np.linalg.norm(ours - true, axis=1))
    spine_err = np.concatenate(spine_err) if spine_err else np.zeros(1)

    def Lab_of(patch: dict) -> np.ndarray:
        rgb = patch_mean(image[..., :3], tuple(patch["rect_mm"]), ppm)
        return XYZ_to_Lab_d65(rgb @ REC709_TO_XYZ.T)

    patches = truth["patches"]
    ramp = [p for p in patches if p["role"] == "neutral_test"]
    chroma = [float(np.hypot(*Lab_of(p)[1:])) for p in ramp]
    ramp_rgb = np.array([patch_mean(image[..., :3], tuple(p["rect_mm"]), ppm) for p in ramp])
    ramp_refl = np.array([np.mean(p["reflectance"]) for p in ramp])
    r2 = []
    for k in range(3):
        y = ramp_rgb[:, k]
        slope = float(ramp_refl @ y / (ramp_refl @ ramp_refl))
        r2.append(1.0 - float(np.sum((y - slope * ramp_refl) ** 2) / np.sum((y - y.mean()) ** 2)))
    swatches = [p for p in patches if p["role"] == "test_swatch"]
    de = _delta_e(
        np.array([Lab_of(p) for p in swatches]), np.array([p["lab_d65"] for p in swatches])
    )
    cc = meta["colour_correction"]
    de_limit = oracle_delta_e(
        truth, cc["method"], cc["source"], truth_path.with_name(f"{stem}.dng")
    )
    return {
        "camera": truth["camera"],
        "illuminant": truth["illuminant"],
        "tilt_deg": truth["pose"]["tilt_deg"],
        "colour_correction": f"{cc['source']}:{cc['method']}",
        "reprojection_rms_px": float(np.sqrt(np.mean(err**2))),
        "fiducial_fit_rms_px": float(meta["sheet"]["reprojection_rms_px"]),
        "spine_position_error_px": float(spine_err.max()),
        "spine_position_error_mean_px": float(spine_err.mean()),
        "neutral_chroma_max": float(max(chroma)),
        "delta_e2000_mean": float(de.mean()),
        "delta_e2000_max": float(de.max()),
        "delta_e2000_mean_limit": float(de_limit.mean()),
        "delta_e2000_max_limit": float(de_limit.max()),
        "linearity_r2_min": float(min(r2)),
    }


def _marker_corners_mm(meta: dict) -> dict[str, np.ndarray]:
    sheet = sheet_layout(meta["sheet"]["paper"], meta["sheet"]["layout"])
    return {str(k): v for k, v in sheet.marker_corners_mm().items()}


def evaluate_decode(truth_dir: Path, decoded_dir: Path) -> dict:
    """Metrics for every ``*.truth.json`` in ``truth_dir`` whose capture was decoded."""
    captures = {}
    for truth_path in sorted(Path(truth_dir).glob("*.truth.json")):
        stem = truth_path.name.removesuffix(".truth.json")
        if (Path(decoded_dir) / f"{stem}.json").is_file():
            captures[stem] = evaluate_capture(truth_path, Path(decoded_dir))
    if not captures:
        raise FileNotFoundError(
            f"no decoded capture in {decoded_dir} matches a truth file "
            f"in {truth_dir}; run `python -m pipeline decode` first"
        )
    worst: dict = {}
    for metrics in captures.values():
        for key, value in metrics.items():
            if isinstance(value, float):
                better_low = key != "linearity_r2_min"
                if key not in worst:
                    worst[key] = value
                else:
                    worst[key] = max(worst[key], value) if better_low else min(worst[key], value)
    worst["delta_e2000_gap_max"] = max(
        m["delta_e2000_mean"] - m["delta_e2000_mean_limit"] for m in captures.values()
    )
    return {**{k: round(v, 6) for k, v in worst.items()}, "captures": captures}
