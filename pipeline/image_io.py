"""Image I/O at the edge of the pipeline, through OpenImageIO (EXR, TIFF, PNG, JPEG).

Writers are atomic and deterministic: no timestamps, attributes in sorted order.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from pipeline.atomic import atomic_path
from pipeline.colorimetry.srgb import srgb_encode

FIXED_DATETIME = "1980:01:01 00:00:00"
"""The ``DateTime`` of written EXRs and textures: OpenImageIO stamps the current time into
EXR and TIFF headers that have none, so the same pixels would give different bytes."""


def _write(path: Path, image: np.ndarray, spec: oiio.ImageSpec) -> None:
    """Write pixels with a prepared spec to a temporary file, then rename it onto ``path``."""
    with atomic_path(Path(path)) as tmp:
        out = oiio.ImageOutput.create(str(tmp))
        if out is None or not out.open(str(tmp), spec):
            raise OSError(f"{path}: cannot write image ({oiio.geterror()})")
        ok = out.write_image(image)
        out.close()
        if not ok:
            raise OSError(f"{path}: cannot write image ({oiio.geterror()})")


def write_exr(path: Path, image: np.ndarray, attributes: dict[str, str | float | int]) -> None:
    """Write a linear float image as a half-float, ZIP-compressed EXR with attributes.

    Parameters
    ----------
    path
        Output ``.exr`` path (written to a temporary file and renamed).
    image
        ``(H, W, C)`` float array.
    attributes
        Header attributes, e.g. ``{"exemplar:source_sha256": "..."}``; EXR keeps them.
    """
    image = np.ascontiguousarray(image, dtype=np.float32)
    h, w, c = image.shape
    spec = oiio.ImageSpec(w, h, c, oiio.HALF)
    spec.attribute("compression", "zip")
    spec.attribute("oiio:ColorSpace", "lin_rec709")
    spec.attribute("DateTime", FIXED_DATETIME)
    for key in sorted(attributes):
        spec.attribute(key, attributes[key])
    _write(path, image, spec)


def read_image(path: Path) -> tuple[np.ndarray, dict[str, object]]:
    """Read any OpenImageIO format as float32 ``(H, W, C)`` plus its header attributes."""
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise OSError(oiio.geterror() or "unreadable image")
    try:
        spec = inp.spec()
        pixels = inp.read_image(oiio.FLOAT)
        attributes = {a.name: a.value for a in spec.extra_attribs}
        attributes["oiio:format"] = str(spec.format)
        # A truncated or corrupt file can still give pixels (a JPEG's missing rows grey):
        # what the reader reports along the way is an error, not a warning.
        problem = inp.geterror() if inp.has_error else ""
    finally:
        inp.close()
    if pixels is None or problem:
        raise OSError(problem or oiio.geterror() or "no pixels")
    pixels = np.asarray(pixels, dtype=np.float32)
    if pixels.ndim == 2:
        pixels = pixels[..., None]
    return pixels, attributes


def read_grey(path: Path) -> np.ndarray:
    """A grey (or 1-bit) image as float32 ``(H, W)`` in [0, 1] (16-bit PNGs exactly)."""
    return read_image(path)[0][..., 0]


def read_rgb8(path: Path) -> np.ndarray:
    """An 8-bit image (a contact sheet tile, a preview) as uint8 RGB ``(H, W, 3)``."""
    pixels = read_image(path)[0]
    rgb = pixels[..., :3] if pixels.shape[2] >= 3 else np.repeat(pixels[..., :1], 3, axis=2)
    return np.round(rgb * 255.0).astype(np.uint8)


def to_srgb8(linear_rgb: np.ndarray) -> np.ndarray:
    """8-bit sRGB of a linear Rec.709 image."""
    return np.round(srgb_encode(linear_rgb) * 255.0).astype(np.uint8)
