"""Kubelka–Munk layers and CIELAB from spectra, in numpy alone (dissertation §5.3).

The runtime composites with these functions, so they import nothing but numpy.

- :func:`layer_reflectance`: Eq. 5.1, a layer of absorption ``A`` and scattering ``S`` and
  thickness ``h`` over a substrate of reflectance ``ξ`` (all per wavelength, any leading
  shape, broadcast);
- :class:`SpectralWeights`: reflectance spectrum → XYZ under an illuminant, as a matrix.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.colorimetry.cielab import XYZ_to_Lab

S_MIN = 1e-6
"""Scattering below this is treated as this (Eq. 5.1 divides by S)."""


def layer_reflectance(A: np.ndarray, S: np.ndarray, h: float, xi: np.ndarray) -> np.ndarray:
    """Reflectance of a KM layer over a substrate (Eq. 5.1).

    ``R = (1 - ξ (a - b coth(b S h))) / (a - ξ + b coth(b S h))``, ``a = 1 + A / S``,
    ``b = sqrt(a² - 1)``.
    """
    S = np.maximum(S, S_MIN)
    a = 1.0 + A / S
    b = np.sqrt(np.maximum(a * a - 1.0, 1e-12))
    x = np.minimum(b * S * h, 50.0)
    coth = 1.0 / np.tanh(np.maximum(x, 1e-12))
    return (1.0 - xi * (a - b * coth)) / (a - xi + b * coth)


@dataclass(frozen=True)
class SpectralWeights:
    """Reflectance → XYZ at a set of wavelengths: ``XYZ = R @ matrix`` (white: R = 1)."""

    wavelengths_nm: np.ndarray
    matrix: np.ndarray

    @property
    def white(self) -> np.ndarray:
        return self.matrix.sum(axis=0)

    def Lab(self, reflectance: np.ndarray) -> np.ndarray:
        """CIE L*a*b* of reflectance spectra ``(..., n_wavelengths)``."""
        return XYZ_to_Lab(reflectance @ self.matrix, self.white)

    def to_json(self) -> dict:
        return {
            "wavelengths_nm": self.wavelengths_nm.tolist(),
            "matrix": np.round(self.matrix, 12).tolist(),
        }

    @staticmethod
    def from_json(obj: dict) -> SpectralWeights:
        return SpectralWeights(np.array(obj["wavelengths_nm"]), np.array(obj["matrix"]))
