"""Read a capture into linear camera RGB: RAW through rawpy (LibRaw), images through OpenImageIO.

RAW (DNG, CR2/CR3, NEF, ARW, RAF, ORF, …): LibRaw unpacks the sensor data; black level
and white level are removed per CFA site; a 2×2 Bayer mosaic is demosaiced with OpenCV's
edge-aware interpolation (an order of magnitude faster than LibRaw's AHD, which is kept
for other CFAs such as X-Trans). Images (JPEG, PNG, TIFF, EXR): read as float and
linearised through the sRGB curve unless they declare a linear colour space
(docs/architecture.md §2).
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import rawpy
import tifffile

from pipeline.colorimetry.spectra import D65_WHITE_XYZ
from pipeline.colorimetry.srgb import srgb_decode
from pipeline.errors import UnreadableCaptureError
from pipeline.hashing import sha256_file
from pipeline.image_io import read_image

# tifffile logs every malformed tag of a corrupt file; read_linear reports the file once.
logging.getLogger("tifffile").setLevel(logging.CRITICAL)

RAW_SUFFIXES = {
    ".dng",
    ".cr2",
    ".cr3",
    ".crw",
    ".nef",
    ".nrw",
    ".arw",
    ".srf",
    ".sr2",
    ".raf",
    ".orf",
    ".rw2",
    ".pef",
    ".srw",
    ".3fr",
    ".iiq",
    ".erf",
    ".kdc",
    ".mef",
    ".mos",
    ".mrw",
    ".x3f",
}
IMAGE_SUFFIXES = {".jpg", ".jpeg", ".png", ".tif", ".tiff", ".exr"}
NOTE_SUFFIXES = {".md", ".txt"}
"""Files a session folder may hold beside its captures (a README, a licence): not decoded."""

# LibRaw's 2×2 pattern (top-left first, row order) → OpenCV's Bayer code.
_CV_BAYER = {
    "RGGB": cv2.COLOR_BayerBG2RGB_EA,
    "BGGR": cv2.COLOR_BayerRG2RGB_EA,
    "GRBG": cv2.COLOR_BayerGB2RGB_EA,
    "GBRG": cv2.COLOR_BayerGR2RGB_EA,
}

SRGB_TO_XYZ = np.array(
    [
        [0.4124564, 0.3575761, 0.1804375],
        [0.2126729, 0.7151522, 0.0721750],
        [0.0193339, 0.1191920, 0.9503041],
    ]
)


@dataclass(frozen=True)
class LinearCapture:
    """A capture as linear camera-native RGB, 1.0 = sensor saturation."""

    path: Path
    rgb: np.ndarray
    source_sha256: str
    source_kind: str
    make: str
    model: str
    as_shot_multipliers: np.ndarray | None
    xyz_to_camera: np.ndarray | None
    px_per_mm: float | None = None
    """Resolution the file declares (a flatbed scan's dpi), if any."""


@contextlib.contextmanager
def _quiet_stderr() -> Iterator[None]:
    """Silence C-level stderr (LibRaw prints its own errors) for the duration."""
    saved = os.dup(2)
    try:
        with open(os.devnull, "wb") as devnull:
            os.dup2(devnull.fileno(), 2)
            yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


TIFF_METADATA_ERRORS = (
    tifffile.TiffFileError,
    TypeError,
    ValueError,
    KeyError,
    IndexError,
    OSError,
)
"""What tifffile raises on a corrupt header (``min()`` of a tuple and an int, for one): the
make, model or colour matrix it was asked for is then unknown, never a traceback."""


def dng_colour_matrix(path: Path) -> np.ndarray | None:
    """ColorMatrix1 (XYZ → camera) of a DNG, read from its TIFF tags."""
    try:
        with tifffile.TiffFile(path) as tif:
            for page in tif.pages:
                tag = page.tags.get(50721)
                if tag is not None:
                    values = np.asarray(tag.value, dtype=np.float64).reshape(3, 3, 2)
                    with np.errstate(divide="ignore", invalid="ignore"):
                        matrix = values[..., 0] / values[..., 1]
                    return matrix if np.all(np.isfinite(matrix)) else None
    except TIFF_METADATA_ERRORS:
        return None
    return None


def _apply_flip(rgb: np.ndarray, flip: int) -> np.ndarray:
    """LibRaw's orientation code applied to an image (0 none, 3 180°, 5 90° CCW, 6 90° CW)."""
    turns = {0: 0, 3: 2, 5: 1, 6: 3}.get(flip, 0)
    return np.ascontiguousarray(np.rot90(rgb, turns)) if turns else rgb


def _normalised_mosaic(mosaic: np.ndarray, black: np.ndarray, white: float) -> np.ndarray:
    """A Bayer mosaic with black at 0 and white at 65535, per CFA site (uint16).

    ``black`` is the ``(2, 2)`` black level of the four sites. Raw values are integers, so
    each site maps through a 65536-entry table: one lookup per pixel instead of float
    arithmetic over the whole frame (docs/architecture.md §2).
    """
    levels = np.arange(65536, dtype=np.float32)
    out = np.empty(mosaic.shape, np.uint16)
    for i in range(2):
        for j in range(2):
            table = np.clip((levels - black[i, j]) / (white - black[i, j]), 0.0, 1.0)
            out[i::2, j::2] = np.round(table * 65535.0).astype(np.uint16)[mosaic[i::2, j::2]]
    return out


RAW_ERRORS = (rawpy.LibRawError, OSError, NotImplementedError, ValueError, IndexError, cv2.error)
"""What LibRaw, rawpy and the demosaic raise on a corrupt or unsupported RAW file (rawpy
has no pattern for a CFA it does not know: ``NotImplementedError: filters: 148``)."""


def _read_raw(path: Path) -> LinearCapture:
    try:
        return _decode_raw(path)
    except RAW_ERRORS as exc:
        detail = exc.args[0].decode() if exc.args and isinstance(exc.args[0], bytes) else exc
        raise UnreadableCaptureError(
            path,
            f"not a readable RAW file (LibRaw: {detail})",
            "re-copy it from the camera card (it may be truncated), or export it as DNG/TIFF",
        ) from exc


def _decode_raw(path: Path) -> LinearCapture:
    with _quiet_stderr():
        raw = rawpy.imread(str(path))
        mosaic = raw.raw_image_visible.copy()
    with raw:
        colours = raw.color_desc.decode()
        sites = raw.raw_pattern
        pattern = (
            "".join(colours[i] for i in sites.ravel())
            if sites is not None and sites.shape == (2, 2)
            else ""
        )
        if pattern in _CV_BAYER:
            black = np.asarray(raw.black_level_per_channel, dtype=np.float32)[sites]
            u16 = _normalised_mosaic(mosaic, black, float(raw.white_level))
            rgb = cv2.cvtColor(u16, _CV_BAYER[pattern]).astype(np.float32) / 65535.0
        else:
            with _quiet_stderr():
                rgb = (
                    raw.postprocess(
                        use_camera_wb=False,
                        user_wb=[1, 1, 1, 1],
                        output_bps=16,
                        gamma=(1, 1),
                        no_auto_bright=True,
                        adjust_maximum_thr=0.0,
                        output_color=rawpy.ColorSpace.raw,
                        user_flip=0,
                    ).astype(np.float32)
                    / 65535.0
                )
        rgb = _apply_flip(rgb, raw.sizes.flip)
        wb = np.asarray(raw.camera_whitebalance[:3], dtype=np.float64)
        as_shot = wb / wb[1] if np.all(wb > 0) else None
        matrix = np.asarray(raw.rgb_xyz_matrix[:3], dtype=np.float64)
    if not np.any(matrix) and path.suffix.lower() == ".dng":
        matrix = dng_colour_matrix(path)
    elif not np.any(matrix):
        matrix = None
    make, model = _raw_make_model(path)
    return LinearCapture(
        path=path,
        rgb=rgb,
        source_sha256=sha256_file(path),
        source_kind="raw",
        make=make,
        model=model,
        as_shot_multipliers=as_shot,
        xyz_to_camera=matrix,
    )


def _raw_make_model(path: Path) -> tuple[str, str]:
    """Camera make and model from TIFF-based RAW headers (empty when unknown)."""
    try:
        with tifffile.TiffFile(path) as tif:
            tags = tif.pages[0].tags
            make = str(tags[271].value).strip() if 271 in tags else ""
            model = str(tags[272].value).strip() if 272 in tags else ""
            return make, model
    except TIFF_METADATA_ERRORS:
        return "", ""


def _read_image(path: Path) -> LinearCapture:
    try:
        pixels, attributes = read_image(path)
    except OSError as exc:
        raise UnreadableCaptureError(
            path,
            f"not a readable image ({exc})",
            "re-export it as 16-bit TIFF or PNG, or use the camera's RAW file",
        ) from exc
    rgb = pixels[..., :3] if pixels.shape[2] >= 3 else np.repeat(pixels[..., :1], 3, axis=2)
    bad = int((~np.isfinite(rgb)).any(axis=2).sum())
    if bad:
        raise UnreadableCaptureError(
            path,
            f"{bad} pixels are NaN or infinite",
            "re-export it from the application that made it (a capture has finite values)",
        )
    colour_space = str(attributes.get("oiio:ColorSpace", "")).lower()
    linear = "lin" in colour_space or path.suffix.lower() == ".exr"
    if not linear:
        rgb = srgb_decode(rgb).astype(np.float32)
    # Treat the image's RGB as sRGB primaries: camera "native" space is linear sRGB.
    return LinearCapture(
        path=path,
        rgb=np.ascontiguousarray(rgb, dtype=np.float32),
        source_sha256=sha256_file(path),
        source_kind="image",
        make=str(attributes.get("Make", "")),
        model=str(attributes.get("Model", "")),
        as_shot_multipliers=None,
        xyz_to_camera=np.linalg.inv(SRGB_TO_XYZ / D65_WHITE_XYZ[1]),
        px_per_mm=declared_px_per_mm(attributes),
    )


def declared_px_per_mm(attributes: dict[str, object]) -> float | None:
    """The resolution an image header declares (``XResolution`` + ``ResolutionUnit``), in px/mm.

    Scanners write it; cameras write a meaningless 72 or 300 dpi, so it is ignored when
    the header carries exposure data (a photograph) or declares less than 100 dpi.
    """
    if any("ExposureTime" in key or "FNumber" in key for key in attributes):
        return None
    unit = str(attributes.get("ResolutionUnit", "")).lower()
    try:
        value = float(attributes.get("XResolution", 0.0))  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None
    dpi = {"in": value, "inch": value, "cm": value * 2.54}.get(unit, 0.0)
    return dpi / 25.4 if dpi >= 100.0 else None


def read_linear(path: Path) -> LinearCapture:
    """Read a capture file as linear camera RGB.

    Raises
    ------
    UnreadableCaptureError
        Empty, truncated, unknown or corrupt files, with the fix in the message.
    """
    path = Path(path)
    if not path.is_file():
        raise UnreadableCaptureError(path, "no such file", "check the path")
    if path.stat().st_size == 0:
        raise UnreadableCaptureError(
            path, "empty file (0 bytes)", "copy it again from the camera card"
        )
    suffix = path.suffix.lower()
    if suffix in RAW_SUFFIXES:
        return _read_raw(path)
    if suffix in IMAGE_SUFFIXES:
        return _read_image(path)
    raise UnreadableCaptureError(
        path,
        f"unknown file type {path.suffix!r}",
        f"use a camera RAW ({', '.join(sorted(RAW_SUFFIXES))}) or JPEG/PNG/TIFF/EXR",
    )
