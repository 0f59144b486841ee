"""The sRGB transfer function (IEC 61966-2-1), numpy alone: the one the pipeline and the
runtime encode and decode 8-bit pictures with.

>>> float(srgb_encode(np.array(0.18)).round(4))
0.4614
>>> float(srgb_decode(srgb_encode(np.array(0.5))).round(6))
0.5
"""

from __future__ import annotations

import numpy as np


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """sRGB-encoded values of linear values (clipped to [0, 1] first)."""
    x = np.clip(linear, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def srgb_decode(encoded: np.ndarray) -> np.ndarray:
    """Linear values of sRGB-encoded ones (clipped to [0, 1] first); inverse of
    :func:`srgb_encode`."""
    x = np.clip(encoded, 0.0, 1.0)
    return np.where(x <= 0.04045, x / 12.92, np.power((x + 0.055) / 1.055, 2.4))
