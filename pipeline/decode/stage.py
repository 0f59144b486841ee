"""The ``decode`` stage: captures → rectified, white-balanced, colour-corrected linear EXR.

Per capture (docs/architecture.md §2): linear decode (:mod:`raw_input`), sheet location
(:mod:`fiducials`), rectification to ``px_per_mm``, flat field and white balance from the
sheet's white card, colour correction (a ColorChecker fit when one is visible, else the
camera matrix), linear Rec.709/D65. Without a sheet (``--no-sheet``, or no marker visible)
the image is kept as shot and calibrated from a ColorChecker, the as-shot white balance or
the paper.

Writes per capture ``<stem>.exr`` (with provenance attributes), ``<stem>.json`` (the same
metadata) and ``<stem>.preview.png``; per run ``contact_sheet.png``.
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
from pipeline.atomic import outputs_together, write_json_atomic
from pipeline.capture.sheet import mm_to_px_matrix, rect_to_px_slices
from pipeline.colorimetry.colour_science import colour
from pipeline.colorimetry.correction import ColourCorrection, apply_correction, fit_correction
from pipeline.colorimetry.spectra import (
    XYZ_to_Lab_d65,
    colorchecker_reference_Lab,
    reflectances_colorchecker,
    xyz_weights_d65,
)
from pipeline.contact_sheet import contact_sheet, thumbnail
from pipeline.decode.calibration import (
    XYZ_TO_REC709,
    apply_to_image,
    colorchecker_present,
    dng_matrix_correction,
    flat_field,
    patch_mean,
    white_balance_gains,
)
from pipeline.decode.colorchecker import find_colorchecker, sample_colorchecker
from pipeline.decode.fiducials import SheetDetection, detection_image, locate_sheet
from pipeline.decode.raw_input import LinearCapture, read_linear
from pipeline.decode.scale_bar import find_scale_bars
from pipeline.errors import ExposureError, InputError
from pipeline.image_io import to_srgb8, write_exr
from pipeline.parallel import ItemResult, run_items
from pipeline.png import write_png
from pipeline.progress import report, sweep_stopped_run

SCALE_BAR_MM = 50.8
"""Printed length of the scan sheets' scale bars (2 inches)."""
RESOLUTION_TOLERANCE = 0.05
"""A scale bar and a stated resolution further apart than this are reported."""

CC_NEUTRAL_FOR_WB = 19
"""ColorChecker patch 20 ("neutral 8"), bright but never clipped: sets WB without a sheet."""


@dataclass
class DecodedCapture:
    """A decoded capture: linear Rec.709 pixels and everything known about how."""

    stem: str
    image: np.ndarray
    metadata: dict
    overlays: list[tuple[np.ndarray, tuple[int, int, int]]] = field(default_factory=list)


def _check_exposure(capture: LinearCapture) -> None:
    sample = capture.rgb[::8, ::8]
    if float(np.percentile(sample, 99.9)) < 0.002:
        raise ExposureError(
            capture.path,
            "all-black frame (no signal above the black level)",
            "retake it without the lens cap and with a longer exposure",
        )
    if float(np.mean(sample.min(axis=2) >= 0.999)) > 0.5:
        raise ExposureError(
            capture.path, "over half of the frame is clipped white", "retake it 2–3 stops darker"
        )


def _colorchecker_reference_XYZ() -> np.ndarray:
    return reflectances_colorchecker() @ xyz_weights_d65()


def _matrix_correction(capture: LinearCapture, gains: np.ndarray) -> tuple[ColourCorrection, str]:
    """Colour correction without a chart: the camera matrix, else treat RGB as Rec.709."""
    if capture.xyz_to_camera is not None:
        return dng_matrix_correction(capture.xyz_to_camera, gains), "camera_matrix"
    return ColourCorrection("linear_3x3", np.linalg.inv(XYZ_TO_REC709).T), "none"


def _rectify(capture: LinearCapture, detection: SheetDetection, px_per_mm: float) -> np.ndarray:
    sheet = detection.sheet
    size = (round(sheet.width_mm * px_per_mm), round(sheet.height_mm * px_per_mm))
    rect_to_capture = detection.H_mm_to_capture @ np.linalg.inv(mm_to_px_matrix(px_per_mm))
    return cv2.warpPerspective(
        capture.rgb,
        rect_to_capture,
        size,
        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=(0, 0, 0),
    )


def _decode_sheet(
    capture: LinearCapture, detection: SheetDetection, params: dict, meta: dict
) -> tuple[np.ndarray, list]:
    """Rectify, flat-field, white-balance and colour-correct a capture of the sheet."""
    ppm = float(params["px_per_mm"])
    sheet = detection.sheet
    rect = _rectify(capture, detection, ppm)
    field_ = flat_field(rect, sheet, ppm)
    rect /= field_[..., None]
    white = patch_mean(rect, sheet.white_patch, ppm)
    if np.all(np.isfinite(white)) and white.max() < 0.98:
        gains = white_balance_gains(white, params["white_reflectance"])
        wb_source = "sheet_white"
    else:
        grey = patch_mean(rect, sheet.grey_patch, ppm)
        gains = white_balance_gains(grey, params["grey_reflectance"])
        wb_source = "sheet_grey"
        meta["warnings"].append("white card clipped or hidden: white balance from the grey card")
    rect *= gains.astype(np.float32)
    cc_rgb = np.array([patch_mean(rect, r, ppm) for r in sheet.colorchecker_patches])
    if colorchecker_present(cc_rgb):
        correction = fit_correction(
            cc_rgb, _colorchecker_reference_XYZ(), params["correction_model"]
        )
        cc_source = "colorchecker"
        samples = {"colorchecker_rgb": np.round(cc_rgb, 9).tolist()}
    else:
        correction, cc_source = _matrix_correction(capture, gains)
        samples = {}
    meta.update(
        mode="sheet",
        sheet=detection.to_json(),
        px_per_mm=ppm,
        flat_field_min=round(float(field_.min()), 6),
        white_balance={"source": wb_source, "multipliers": np.round(gains, 9).tolist()},
        colour_correction={"source": cc_source, **correction.to_json(), **samples},
    )
    overlays = [
        (_rect_px(r, ppm), (255, 0, 255))
        for r in (sheet.white_patch, sheet.grey_patch, *sheet.colorchecker_patches)
    ]
    return apply_to_image(correction, rect), overlays


def _rect_px(rect_mm: tuple[float, float, float, float], ppm: float) -> np.ndarray:
    rows, cols = rect_to_px_slices(rect_mm, ppm)
    return np.array(
        [
            [cols.start, rows.start],
            [cols.stop, rows.start],
            [cols.stop, rows.stop],
            [cols.start, rows.stop],
        ],
        dtype=np.float64,
    )


def _scan_resolution(capture: LinearCapture, params: dict, meta: dict) -> float | None:
    """A scan's px/mm: ``--scan-dpi``, else the file's dpi tag, cross-checked by the sheet's
    scale bars where it has them — more than :data:`RESOLUTION_TOLERANCE` apart, the bars
    win, with a warning — else the bars alone; recorded in ``meta["scan_resolution"]``."""
    stated, source = capture.px_per_mm, "file metadata"
    if params.get("scan_dpi") is not None:
        stated, source = float(params["scan_dpi"]) / 25.4, "--scan-dpi"
    record: dict = {"stated_px_per_mm": None if stated is None else round(stated, 6)}
    bars = find_scale_bars(capture.rgb)
    if bars is not None:
        measured = bars.px_per_mm(SCALE_BAR_MM)
        record["scale_bars"] = {
            "length_px": round(bars.length_px, 3),
            "bar_mm": SCALE_BAR_MM,
            "corners_px": [np.round(c, 2).tolist() for c in bars.corners],
        }
        if stated is None:
            stated, source = measured, "scale bar"
        elif abs(measured / stated - 1) > RESOLUTION_TOLERANCE:
            meta["warnings"].append(
                f"the scale bar measures {measured * 25.4:.0f} dpi, {source} says "
                f"{stated * 25.4:.0f} dpi: using the bar's"
            )
            stated, source = measured, "scale bar"
    if stated is None:
        return None
    meta["scan_resolution"] = {**record, "source": source, "px_per_mm": round(stated, 6)}
    return stated


def _decode_unrectified(
    capture: LinearCapture, params: dict, meta: dict
) -> tuple[np.ndarray, list]:
    """Calibrate a capture without the sheet: ColorChecker, else as-shot, else paper."""
    rgb = capture.rgb
    box = find_colorchecker(rgb)
    overlays = []
    if box is not None:
        cc_raw = sample_colorchecker(rgb, box)
        reference = _colorchecker_reference_XYZ()
        gains = white_balance_gains(cc_raw[CC_NEUTRAL_FOR_WB], reference[CC_NEUTRAL_FOR_WB, 1])
        correction = fit_correction(cc_raw * gains, reference, params["correction_model"])
        wb_source, cc_source = "colorchecker", "colorchecker"
        fitted_Lab = XYZ_to_Lab_d65(apply_correction(correction, cc_raw * gains))
        delta_e = colour.delta_E(fitted_Lab, colorchecker_reference_Lab(), method="CIE 2000")
        meta["colorchecker"] = {
            "box_px": np.round(box, 3).tolist(),
            "delta_e2000": np.round(delta_e, 4).tolist(),
            "delta_e2000_mean": round(float(delta_e.mean()), 4),
            "delta_e2000_max": round(float(delta_e.max()), 4),
        }
        overlays.append((box, (255, 0, 255)))
        samples = {"colorchecker_rgb": np.round(cc_raw * gains, 9).tolist()}
    else:
        samples = {}
        if capture.as_shot_multipliers is not None:
            gains, wb_source = np.asarray(capture.as_shot_multipliers), "as_shot"
        else:
            grey = rgb[::4, ::4].mean(axis=2)
            bright = rgb[::4, ::4][grey >= np.percentile(grey, 98)]
            gains, wb_source = white_balance_gains(bright.mean(axis=0), 1.0), "paper"
        correction, cc_source = _matrix_correction(capture, gains)
    meta.update(
        mode="no_sheet",
        white_balance={"source": wb_source, "multipliers": np.round(gains, 9).tolist()},
        colour_correction={"source": cc_source, **correction.to_json(), **samples},
    )
    image = apply_to_image(correction, rgb * gains.astype(np.float32))
    scan_px_per_mm = _scan_resolution(capture, params, meta)
    if scan_px_per_mm is None:
        meta["warnings"].append(
            "no scan resolution (no dpi in the file, no --scan-dpi, no scale bar on the "
            "sheet): the mask stage needs --px-per-mm"
        )
        return image, overlays
    # A scan with a known resolution is resampled to the sheet resolution, so exemplars
    # from scans and from photographed sheets share one px/mm.
    scale = float(params["px_per_mm"]) / scan_px_per_mm
    size = (round(image.shape[1] * scale), round(image.shape[0] * scale))
    image = cv2.resize(image, size, interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)
    meta.update(px_per_mm=float(params["px_per_mm"]), scan_px_per_mm=round(scan_px_per_mm, 6))
    return image, [(quad * scale, colour_bgr) for quad, colour_bgr in overlays]


def decode_capture(path: Path, params: dict, no_sheet: bool = False) -> DecodedCapture:
    """Decode one capture file (pure apart from reading ``path``).

    Raises
    ------
    InputError
        Unreadable file, black frame, or a sheet with too few markers — each message names
        the file and the fix.
    """
    capture = read_linear(Path(path))
    _check_exposure(capture)
    meta: dict = {
        "pipeline_version": __version__,
        "source": Path(path).name,
        "source_sha256": capture.source_sha256,
        "source_kind": capture.source_kind,
        "camera": {"make": capture.make, "model": capture.model},
        "capture_size": [int(capture.rgb.shape[1]), int(capture.rgb.shape[0])],
        "warnings": [],
    }
    detection = None if no_sheet else locate_sheet(capture.path, detection_image(capture.rgb))
    if detection is None:
        if not no_sheet:
            meta["warnings"].append(
                "no capture-sheet marker visible: decoded without rectification "
                "(as with --no-sheet)"
            )
        image, overlays = _decode_unrectified(capture, params, meta)
    else:
        image, overlays = _decode_sheet(capture, detection, params, meta)
    return DecodedCapture(stem=Path(path).stem, image=image, metadata=meta, overlays=overlays)


def exr_attributes(meta: dict) -> dict[str, str | float]:
    """EXR header attributes carrying a decode's provenance."""
    sheet = meta.get("sheet", {})
    return {
        "exemplar:source_sha256": meta["source_sha256"],
        "exemplar:source": meta["source"],
        "exemplar:camera_make": meta["camera"]["make"],
        "exemplar:camera_model": meta["camera"]["model"],
        "exemplar:wb_multipliers": json.dumps(meta["white_balance"]["multipliers"]),
        "exemplar:wb_source": meta["white_balance"]["source"],
        "exemplar:ccm": json.dumps(meta["colour_correction"]),
        "exemplar:homography_mm_to_capture": json.dumps(sheet.get("homography_mm_to_capture")),
        "exemplar:px_per_mm": float(meta.get("px_per_mm", 0.0)),
        "exemplar:mode": meta["mode"],
        "exemplar:pipeline_version": meta["pipeline_version"],
    }


def write_decoded(decoded: DecodedCapture, out_dir: Path) -> np.ndarray:
    """Write EXR, preview and JSON, all three or none; return the preview (8-bit sRGB)
    with overlays."""
    scale = min(1.0, 1200.0 / max(decoded.image.shape[:2]))
    small = cv2.resize(decoded.image, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    preview = to_srgb8(small)
    with outputs_together(out_dir, decoded.stem) as staging:
        attributes = exr_attributes(decoded.metadata)
        write_exr(staging / f"{decoded.stem}.exr", decoded.image, attributes)
        write_png(staging / f"{decoded.stem}.preview.png", preview)
        write_json_atomic(staging / f"{decoded.stem}.json", decoded.metadata)
    annotated = np.ascontiguousarray(preview)
    for quad, colour_bgr in decoded.overlays:
        pts = np.round(quad * scale).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(annotated, [pts], True, colour_bgr, 1, cv2.LINE_AA)
    return annotated


def decode_one(path: Path, out_dir: Path, params: dict, no_sheet: bool) -> ItemResult:
    """Decode one input and write its outputs: the lines to report and its contact tile.

    A failure writes nothing and comes back as one ``error:`` line without a tile.
    """
    try:
        decoded = decode_capture(path, params, no_sheet)
    except InputError as exc:
        return ItemResult("failed", [f"error: {exc}"])
    messages = [f"warning: {path}: {message}" for message in decoded.metadata["warnings"]]
    preview = write_decoded(decoded, out_dir)
    wb = decoded.metadata["white_balance"]["source"]
    cc = decoded.metadata["colour_correction"]["source"]
    tile = (thumbnail(preview, 360), [decoded.stem, f"WB {wb}, colour {cc}"])
    return ItemResult("done", messages, tile)


def run_decode(inputs: list[Path], out_dir: Path, params: dict, no_sheet: bool = False) -> int:
    """Decode every input, on every core; report each failure on one line; exit status.

    Failures do not stop the others; nothing partial is written for a failed input.
    Exit status 0 when all decoded, 2 when any failed.
    """
    sweep_stopped_run(out_dir, "decode")
    failed = 0
    seen: dict[str, Path] = {}
    todo = []
    for path in inputs:
        if path.stem in seen:
            clash = InputError(
                path,
                f"same file name as {seen[path.stem]}",
                "rename one of them; outputs are named after the file stem",
            )
            report(f"error: {clash}")
            failed += 1
            continue
        seen[path.stem] = path
        todo.append(path)
    work = partial(decode_one, out_dir=out_dir, params=params, no_sheet=no_sheet)
    outcomes, tiles = run_items(work, todo, desc="decode", unit="capture", out_dir=out_dir)
    failed += outcomes["failed"]
    if tiles:
        write_png(out_dir / "contact_sheet.png", contact_sheet(tiles))
    print(
        f"decoded {len(inputs) - failed} of {len(inputs)} captures into {out_dir}"
        + (f" (contact sheet: {out_dir / 'contact_sheet.png'})" if tiles else ""),
        file=sys.stderr,
    )
    return 2 if failed else 0
