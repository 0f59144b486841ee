"""sRGB ↔ CIELAB (D65) for the runtime, numpy alone (dissertation §3.6 colours in CIELAB)."""

from __future__ import annotations

import numpy as np

from pipeline.colorimetry.cielab import Lab_to_XYZ, XYZ_to_Lab
from pipeline.colorimetry.srgb import srgb_decode, srgb_encode

SRGB_TO_XYZ = np.array(
    [
        [0.4124564, 0.3575761, 0.1804375],
        [0.2126729, 0.7151522, 0.0721750],
        [0.0193339, 0.1191920, 0.9503041],
    ]
)
XYZ_TO_SRGB = np.linalg.inv(SRGB_TO_XYZ)
D65_WHITE = SRGB_TO_XYZ.sum(axis=1)


def srgb_to_Lab(rgb: np.ndarray) -> np.ndarray:
    """CIELAB of sRGB colours in [0, 1] (``(..., 3)``)."""
    linear = srgb_decode(np.asarray(rgb, np.float64))
    return XYZ_to_Lab(linear @ SRGB_TO_XYZ.T, D65_WHITE)


def Lab_to_srgb(Lab: np.ndarray) -> np.ndarray:
    """sRGB in [0, 1] of CIELAB colours (out-of-gamut values clipped)."""
    return srgb_encode(Lab_to_XYZ(np.asarray(Lab, np.float64), D65_WHITE) @ XYZ_TO_SRGB.T)


def parse_colour(colour) -> np.ndarray:
    """A colour as ``"#rrggbb"``, an sRGB triple in [0, 1] or ``("lab", L, a, b)``.

    Returns its CIELAB.

    Raises
    ------
    ValueError
        Anything else.
    """
    if isinstance(colour, str) and len(colour) == 7 and colour.startswith("#"):
        try:
            rgb = [int(colour[k : k + 2], 16) / 255.0 for k in (1, 3, 5)]
        except ValueError as exc:
            raise ValueError(f"colour {colour!r} is not #rrggbb") from exc
        return srgb_to_Lab(np.array(rgb))
    if isinstance(colour, tuple | list) and len(colour) == 4 and colour[0] == "lab":
        try:
            Lab = np.array(colour[1:], np.float64)
        except (TypeError, ValueError):
            Lab = np.full(3, np.nan)
        if not (np.all(np.isfinite(Lab)) and 0 <= Lab[0] <= 100 and np.all(np.abs(Lab[1:]) <= 200)):
            raise ValueError(f"colour {colour!r}: CIELAB needs L 0-100 and |a|, |b| <= 200")
        return Lab
    try:
        values = np.asarray(colour, np.float64)
    except (TypeError, ValueError):
        values = np.zeros(0)
    if (
        values.shape == (3,)
        and np.all(np.isfinite(values))
        and np.all((0 <= values) & (values <= 1))
    ):
        return srgb_to_Lab(values)
    raise ValueError(
        f"colour {colour!r}: give '#rrggbb', an sRGB triple in [0, 1] or ('lab', L, a, b)"
    )


def lab_to_hex(Lab) -> str:
    """``#rrggbb`` of a CIELAB colour (clipped into sRGB).

    >>> lab_to_hex(parse_colour("#a02020"))
    '#a02020'
    """
    rgb = np.round(np.clip(Lab_to_srgb(np.asarray(Lab, np.float64)), 0, 1) * 255).astype(int)
    return "#" + "".join(f"{v:02x}" for v in rgb)
