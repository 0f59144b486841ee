"""Paint-aware colour correction of chart cells (dissertation §5.4; docs/architecture.md §2, §8).

The decoder's correction, fitted on a ColorChecker, maps camera RGB to XYZ with one smooth
function for every spectrum. A camera that is not colorimetric sees some spectra alike that
an eye tells apart (metamerism), so paint colours keep an error no such fit removes: on the
simulated Nikon 5100 under D65, 1.5 ΔE2000 mean on chart paints for a noise-free camera.

A chart's colours are not arbitrary spectra, though: they are Kubelka–Munk mixtures and
glazes (Eq. 5.1) of the paints the painter mixed from. Where the camera's spectral
sensitivities are known (colour-science's measured cameras, or the ideal colorimeter), and
the decoder measured a ColorChecker, the cells are corrected for those paints:

1. :func:`estimate_light`: the illuminant (colour-science's named ones and black bodies
   every 100 K) whose predicted ColorChecker responses match the decoded ones best, up to
   one gain per channel (the white balance);
2. :func:`paper_from_substrate`: the chart's paper, from its bare-paper cell;
3. :func:`training_reflectances`: :data:`TRAINING_SAMPLES` spectra of one or two layers of
   random mixtures of the declared paints, at random thickness, on that paper — no
   chart's own mixtures or thickness;
4. :func:`fit_paint_correction`: a local thin-plate-spline RBF (scipy) from the cube root
   of white-balanced camera RGB under that light to D65 CIELAB.

On noise-free cells of simulated charts this leaves 0.2–0.3 ΔE2000 mean (the ColorChecker
fit: 1.5–2.2), on the simulator's paper or a cream one. Trained with camera sensitivities
off by smooth 5 % errors it left 0.30 instead of 0.22, with the paints' K and S off by
smooth 20 % errors 0.28. Per chart, reading the light costs 0.05 s, fitting and applying
the correction 0.2 s.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np
from scipy.interpolate import RBFInterpolator

from pipeline.colorimetry.spectra import (
    WAVELENGTHS_NM,
    camera_names,
    camera_weights,
    illuminant_names,
    parametric_illuminant_names,
    reflectance_to_Lab_d65,
    reflectances_colorchecker,
    to_wavelength_grid,
)
from pipeline.pigment.km import layer_reflectance
from pipeline.pigment.paints import Paints

TRAINING_SAMPLES = 20000
TRAINING_SEED = 0
THICKNESS_RANGE = (0.05, 1.5)
"""Layer thickness of the training spectra, in the paint data's units (thin chart 0.25,
thick 0.75)."""
PAPER_SCALE = (0.93, 1.07)
PAPER_TILT = 0.02
"""Training papers: the chart's own paper (:func:`paper_from_substrate`) scaled within
:data:`PAPER_SCALE` (light falloff, exposure) and tilted by up to ± this over each 200 nm."""
SHARES = (0.7, 0.95)
"""Training spectra below the first share are a glaze over a base, up to the second a
single layer on paper, the rest bare paper."""
DIRICHLET = 1.0
RBF_NEIGHBOURS = 50
RBF_SMOOTHING = 1e-3
"""Chosen on noise-free held-out charts (seeds 100–109, thin and thick, Nikon, D65; then
seeds 100–105 on the simulator's and a cream paper): 0.19 ΔE2000 mean; 50 or 100
neighbours, smoothing 1e-3 or 1e-2, the paper scaled ±3 % or ±7 % all within 0.005 of
it; Dirichlet(0.7) 0.21, smoothing 1e-4 0.21."""
LIGHT_RESIDUAL_MAX = 0.03
"""Above this RMS log-ratio, no candidate light explains the ColorChecker's responses."""


@dataclass(frozen=True)
class LightEstimate:
    """The best library illuminant, the per-channel gains and the RMS log residual."""

    illuminant: str
    gains: np.ndarray
    residual: float


def known_camera(model: str) -> str | None:
    """The camera of a decoded capture's ``model`` whose sensitivities are known, if any."""
    return model if model in camera_names() else None


@cache
def _white_balanced_weights(camera: str, illuminant: str) -> np.ndarray:
    """``(L, 3)``: white-balanced camera RGB = reflectance @ these (a perfect white: 1)."""
    weights = camera_weights(camera, illuminant)
    return weights / weights.sum(axis=0)


def _white_balanced(reflectance: np.ndarray, camera: str, illuminant: str) -> np.ndarray:
    """Camera RGB of ``reflectance`` (..., L), a perfect white reading (1, 1, 1)."""
    return reflectance @ _white_balanced_weights(camera, illuminant)


def estimate_light(camera: str, colorchecker_rgb: np.ndarray) -> LightEstimate:
    """The illuminant under which ``camera`` best explains the ColorChecker: a named one
    (:func:`~pipeline.colorimetry.spectra.illuminant_names`) or a black body
    (:func:`~pipeline.colorimetry.spectra.parametric_illuminant_names`).

    Parameters
    ----------
    camera
        A name of :func:`pipeline.colorimetry.spectra.camera_names`.
    colorchecker_rgb
        ``(24, 3)`` white-balanced camera RGB of the sheet's ColorChecker (decode meta).

    Returns
    -------
    LightEstimate
        Gains take the predicted responses to the observed ones (per channel, the mean log
        ratio); the residual is what remains (RMS of the log ratios, all channels).
    """
    observed = np.log(np.maximum(np.asarray(colorchecker_rgb, np.float64), 1e-4))
    reflectance = reflectances_colorchecker()
    best = None
    for name in illuminant_names() + parametric_illuminant_names():
        predicted = np.log(np.maximum(_white_balanced(reflectance, camera, name), 1e-4))
        log_gain = (observed - predicted).mean(axis=0)
        residual = float(np.sqrt(np.mean((observed - predicted - log_gain) ** 2)))
        if best is None or residual < best.residual:
            best = LightEstimate(name, np.exp(log_gain), residual)
    return best


def _wavelength_tilt() -> np.ndarray:
    return (WAVELENGTHS_NM - WAVELENGTHS_NM.mean()) / 200.0


def paper_from_substrate(
    substrate_rgb: np.ndarray, camera: str, light: LightEstimate
) -> np.ndarray:
    """The smoothest paper that reads ``substrate_rgb`` (the bare-paper cell's decoded
    white-balanced camera RGB) under ``light``: a reflectance quadratic in wavelength
    (three unknowns for three channels), clipped to (0.01, 1).
    """
    tilt = _wavelength_tilt()
    basis = np.stack([np.ones_like(tilt), tilt, tilt * tilt], axis=1)  # (L, 3)
    response = basis.T @ _white_balanced_weights(camera, light.illuminant)  # (terms, channels)
    rgb = np.asarray(substrate_rgb, np.float64) / light.gains
    return np.clip(basis @ np.linalg.solve(response.T, rgb), 0.01, 1.0)


def training_reflectances(
    paints: Paints, paper: np.ndarray, n: int = TRAINING_SAMPLES
) -> np.ndarray:
    """``(n, L)`` spectra on :data:`WAVELENGTHS_NM`: layers of mixtures of ``paints``.

    A glaze of one random mixture over another on the paper, a single layer on it, or the
    bare paper (:data:`SHARES`); mixtures Dirichlet(:data:`DIRICHLET`) over the paints,
    thickness uniform in :data:`THICKNESS_RANGE`, the paper varied as
    :data:`PAPER_SCALE`, :data:`PAPER_TILT` say. Seeded: the same inputs, the same set.
    """
    rng = np.random.default_rng(TRAINING_SEED)
    K = to_wavelength_grid(paints.K, paints.wavelengths_nm)
    S = to_wavelength_grid(paints.S, paints.wavelengths_nm)
    tilt = rng.uniform(-PAPER_TILT, PAPER_TILT, (n, 1)) * _wavelength_tilt()
    papers = np.asarray(paper)[None] * rng.uniform(*PAPER_SCALE, (n, 1)) + tilt
    mixtures = rng.dirichlet(np.full(len(paints.names), DIRICHLET), (2, n))
    thickness = rng.uniform(*THICKNESS_RANGE, (2, n, 1))
    base = layer_reflectance(mixtures[0] @ K, mixtures[0] @ S, thickness[0], papers)
    glaze = layer_reflectance(mixtures[1] @ K, mixtures[1] @ S, thickness[1], base)
    kind = rng.random((n, 1))
    return np.where(kind < SHARES[0], glaze, np.where(kind < SHARES[1], base, papers))


def fit_paint_correction(
    paints: Paints, camera: str, illuminant: str, paper: np.ndarray
) -> RBFInterpolator:
    """RBF from ``cbrt`` of white-balanced camera RGB to D65 CIELAB, for these paints on
    this paper."""
    reflectance = training_reflectances(paints, paper)
    rgb = _white_balanced(reflectance, camera, illuminant)
    return RBFInterpolator(
        np.cbrt(rgb),
        reflectance_to_Lab_d65(reflectance),
        neighbors=RBF_NEIGHBOURS,
        smoothing=RBF_SMOOTHING,
        kernel="thin_plate_spline",
    )


def paint_corrected_Lab(
    correction: RBFInterpolator, light: LightEstimate, rgb: np.ndarray
) -> np.ndarray:
    """D65 CIELAB ``(m, 3)`` of decoded white-balanced camera RGB ``(m, 3)``."""
    return correction(np.cbrt(np.maximum(np.asarray(rgb, np.float64) / light.gains, 0.0)))
