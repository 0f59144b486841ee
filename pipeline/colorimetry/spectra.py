"""Spectral data and the linear maps from reflectance to camera RGB and to CIE XYZ.

Defines the wavelength grid the simulator renders on, reflectance sets built from
colour-science's bundled measurements (ColorChecker, CIE test colour samples, CQS samples),
illuminants and camera sensitivities, and precomputed weight matrices so that
``reflectance @ W`` gives camera RGB or XYZ (docs/architecture.md §2).

Functions
---------
- :func:`illuminant_sd`, :func:`camera_sensitivities`
- :func:`camera_weights`, :func:`xyz_weights_d65`
- :func:`reflectances_colorchecker`, :func:`reflectances_test_swatches`, :func:`flat_reflectance`
- :func:`to_wavelength_grid`
- :func:`colorchecker_reference_Lab`
"""

from __future__ import annotations

import re
from functools import cache

import numpy as np

from pipeline.colorimetry.colour_science import colour

WAVELENGTHS_NM = np.arange(380.0, 781.0, 10.0)
"""The simulator's spectral grid: 380–780 nm every 10 nm (41 bands)."""

COLORCHECKER_NAME = "BabelColor Average"
"""The ColorChecker reflectances used both to simulate the chart and as the decoder's reference."""

D65_WHITE_XYZ = np.array([0.95047, 1.0, 1.08883])
"""CIE XYZ of the D65 white point, Y = 1 (2° observer)."""

COLORIMETER = "CIE 1931 colorimeter"
"""An ideal colorimetric camera: its sensitivities are the CIE 1931 2° colour-matching
functions (the Luther condition holds), so colour rendition under D65 is exact and what is
left of a measurement's error is the measurement's own (noise, paint, extraction)."""


def _resample(sd: colour.SpectralDistribution) -> np.ndarray:
    """Values of ``sd`` on :data:`WAVELENGTHS_NM`, zero outside its measured range."""
    domain = sd.wavelengths
    return np.interp(WAVELENGTHS_NM, domain, sd.values, left=0.0, right=0.0)


def _resample_reflectance(sd: colour.SpectralDistribution) -> np.ndarray:
    """Reflectance on :data:`WAVELENGTHS_NM`, held constant beyond its measured range."""
    return np.interp(WAVELENGTHS_NM, sd.wavelengths, sd.values)


def illuminant_names() -> list[str]:
    """The named illuminants of :func:`illuminant_sd` (colour-science's ``SDS_ILLUMINANTS``)."""
    return sorted(colour.SDS_ILLUMINANTS)


PARAMETRIC_ILLUMINANT = re.compile(r"Planckian (\d+) K")
"""``Planckian T K``: a black body (tungsten light) of any temperature T in kelvin, for
lights between the named ones (CIE daylights between D50 and D75 are named every 500 K)."""
PLANCKIAN_CCTS = tuple(range(2000, 10001, 100))


def parametric_illuminant_names() -> list[str]:
    """Black bodies every 100 K of :data:`PLANCKIAN_CCTS`."""
    return [f"Planckian {t} K" for t in PLANCKIAN_CCTS]


def resolve_illuminant(name: str) -> str:
    """A named illuminant (exact, or a unique prefix) or a parametric one, as given.

    Raises
    ------
    ValueError
        With the valid names when nothing or more than one thing matches.
    """
    if PARAMETRIC_ILLUMINANT.fullmatch(name):
        return name
    try:
        return resolve_name(name, illuminant_names(), "illuminant")
    except ValueError as exc:
        raise ValueError(f"{exc}; or 'Planckian T K' (T in kelvin)") from None


def measured_camera_names() -> list[str]:
    """Cameras with measured sensitivities (``colour.MSDS_CAMERA_SENSITIVITIES``)."""
    return sorted(colour.MSDS_CAMERA_SENSITIVITIES)


def camera_names() -> list[str]:
    """Names accepted by :func:`camera_sensitivities`: the measured cameras and
    :data:`COLORIMETER`."""
    return [*measured_camera_names(), COLORIMETER]


def _resample_three(msds: colour.MultiSpectralDistributions) -> np.ndarray:
    """The three channels of ``msds`` ``(n_wavelengths, 3)`` on the grid, zero outside."""
    return np.stack(
        [
            np.interp(WAVELENGTHS_NM, msds.wavelengths, msds.values[:, k], left=0, right=0)
            for k in range(3)
        ],
        axis=1,
    )


def _cie_1931_cmfs() -> np.ndarray:
    """CIE 1931 2° colour-matching functions ``(n_wavelengths, 3)`` on the grid."""
    return _resample_three(colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"])


def resolve_name(name: str, choices: list[str], what: str) -> str:
    """Match ``name`` to one of ``choices`` exactly, else by case-insensitive unique prefix.

    Raises
    ------
    ValueError
        With the list of valid names when nothing or more than one thing matches.
    """
    if name in choices:
        return name
    hits = [c for c in choices if c.lower().startswith(name.lower())]
    if len(hits) == 1:
        return hits[0]
    raise ValueError(f"unknown {what} {name!r}; choose one of: {', '.join(choices)}")


@cache
def illuminant_sd(name: str) -> np.ndarray:
    """Relative spectral power of illuminant ``name`` (:func:`resolve_illuminant`) on the
    grid, normalised to max 1."""
    name = resolve_illuminant(name)
    parametric = PARAMETRIC_ILLUMINANT.fullmatch(name)
    if parametric is None:
        sd = colour.SDS_ILLUMINANTS[name]
    else:
        sd = colour.sd_blackbody(float(parametric[1]), colour.SpectralShape(380, 780, 5))
    values = _resample(sd)
    return values / values.max()


@cache
def camera_sensitivities(name: str) -> np.ndarray:
    """Camera spectral sensitivities ``(n_wavelengths, 3)`` for RGB, normalised to max 1."""
    name = resolve_name(name, camera_names(), "camera")
    if name == COLORIMETER:
        values = _cie_1931_cmfs()
    else:
        values = _resample_three(colour.MSDS_CAMERA_SENSITIVITIES[name])
    return values / values.max()


@cache
def camera_weights(camera: str, illuminant: str) -> np.ndarray:
    """Matrix ``W`` (n_wavelengths, 3): camera RGB = reflectance @ W, a perfect white's max = 1."""
    weights = illuminant_sd(illuminant)[:, None] * camera_sensitivities(camera)
    return weights / weights.sum(axis=0).max()


@cache
def xyz_weights_d65() -> np.ndarray:
    """Matrix ``W`` (n_wavelengths, 3): D65 XYZ (2° observer) = reflectance @ W, Y_white = 1."""
    weights = illuminant_sd("D65")[:, None] * _cie_1931_cmfs()
    return weights / weights[:, 1].sum()


def reflectance_to_Lab_d65(reflectance: np.ndarray) -> np.ndarray:
    """CIELAB (D65 white) of reflectance spectra ``(..., n_wavelengths)``."""
    XYZ = reflectance @ xyz_weights_d65()
    return XYZ_to_Lab_d65(XYZ)


def XYZ_to_Lab_d65(XYZ: np.ndarray) -> np.ndarray:
    """CIELAB of XYZ (Y_white = 1) relative to the D65 white."""
    return colour.XYZ_to_Lab(XYZ, colour.xyY_to_xy(colour.XYZ_to_xyY(D65_WHITE_XYZ)))


def to_wavelength_grid(values: np.ndarray, wavelengths_nm: np.ndarray) -> np.ndarray:
    """Spectra ``(..., L)`` sampled at ``wavelengths_nm``, resampled to
    :data:`WAVELENGTHS_NM` (linear; the ends held flat)."""
    rows = values.reshape(-1, values.shape[-1])
    resampled = np.stack([np.interp(WAVELENGTHS_NM, wavelengths_nm, v) for v in rows])
    return resampled.reshape(*values.shape[:-1], len(WAVELENGTHS_NM))


def flat_reflectance(value: float) -> np.ndarray:
    """A spectrally flat (neutral) reflectance of the given value."""
    return np.full(WAVELENGTHS_NM.shape, float(value))


@cache
def reflectances_colorchecker() -> np.ndarray:
    """The 24 ColorChecker patch reflectances ``(24, n_wavelengths)`` in chart order."""
    sds = colour.SDS_COLOURCHECKERS[COLORCHECKER_NAME]
    return np.stack([_resample_reflectance(sd) for sd in sds.values()])


def colorchecker_reference_Lab() -> np.ndarray:
    """Reference CIELAB (D65) of the 24 ColorChecker patches: the decoder's fitting target."""
    return reflectance_to_Lab_d65(reflectances_colorchecker())


@cache
def reflectances_test_swatches() -> tuple[tuple[str, ...], np.ndarray]:
    """Held-out test swatches: real measured paint-like spectra never used for fitting.

    The 14 CIE test colour samples (Munsell paint samples, CIE 13.3) and the 15 CQS samples
    (NIST colour quality scale), as bundled by colour-science.

    Returns
    -------
    names, reflectances
        Swatch names and ``(29, n_wavelengths)`` reflectances.
    """
    names, rows = [], []
    datasets = colour.quality.datasets
    for set_name, sds in (
        ("CIE 1995", datasets.SDS_TCS["CIE 1995"]),
        ("NIST CQS 9.0", datasets.SDS_VS["NIST CQS 9.0"]),
    ):
        for name, sd in sds.items():
            names.append(f"{set_name}:{name}")
            rows.append(_resample_reflectance(sd))
    return tuple(names), np.stack(rows)
