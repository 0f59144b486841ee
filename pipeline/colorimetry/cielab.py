"""CIE 1976 L*a*b* in numpy alone (the runtime and the mask stage use it without colour-science)."""

from __future__ import annotations

import numpy as np


def f_lab(t: np.ndarray) -> np.ndarray:
    """The CIELAB companding function of a relative tristimulus value."""
    delta = 6.0 / 29.0
    return np.where(t > delta**3, np.cbrt(t), t / (3 * delta**2) + 4.0 / 29.0)


def XYZ_to_Lab(XYZ: np.ndarray, white: np.ndarray) -> np.ndarray:
    """CIE L*a*b* of ``XYZ`` (``(..., 3)``) relative to ``white``."""
    fx, fy, fz = np.moveaxis(f_lab(np.asarray(XYZ) / white), -1, 0)
    return np.stack([116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz)], axis=-1)


def Lab_to_XYZ(Lab: np.ndarray, white: np.ndarray) -> np.ndarray:
    """CIE XYZ of ``Lab`` (``(..., 3)``) relative to ``white`` (inverse of :func:`XYZ_to_Lab`)."""
    L, a, b = np.moveaxis(np.asarray(Lab, np.float64), -1, 0)
    fy = (L + 16.0) / 116.0
    f = np.stack([fy + a / 500.0, fy, fy - b / 200.0], axis=-1)
    delta = 6.0 / 29.0
    t = np.where(f > delta, f**3, 3 * delta**2 * (f - 4.0 / 29.0))
    return t * white
