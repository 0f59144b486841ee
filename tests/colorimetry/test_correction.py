"""Colour correction models and the choice between them."""

from __future__ import annotations

import doctest

import numpy as np

import pipeline.colorimetry.correction as correction
from pipeline.colorimetry.colour_science import colour
from pipeline.colorimetry.correction import CORRECTION_METHODS, apply_correction, fit_correction
from pipeline.colorimetry.spectra import (
    D65_WHITE_XYZ,
    XYZ_to_Lab_d65,
    camera_weights,
    flat_reflectance,
    measured_camera_names,
    reflectance_to_Lab_d65,
    reflectances_colorchecker,
    reflectances_test_swatches,
    xyz_weights_d65,
)
from pipeline.decode.calibration import XYZ_TO_REC709, apply_to_image


def test_doctests():
    assert doctest.testmod(correction).failed == 0


def test_fit_is_white_preserving():
    rng = np.random.default_rng(1)
    rgb, XYZ = rng.uniform(0.02, 0.9, (24, 3)), rng.uniform(0.02, 0.9, (24, 3))
    for method in CORRECTION_METHODS:
        fit = fit_correction(rgb, XYZ, method)
        for k in (0.05, 0.4, 1.0):  # every neutral, not just white, maps onto the white axis
            np.testing.assert_allclose(
                apply_correction(fit, np.full((1, 3), k))[0], k * D65_WHITE_XYZ, atol=1e-12
            )


def test_image_pass_matches_the_model_terms():
    """The decoder's compiled per-pixel pass gives ``expand(rgb) @ matrix`` of the registry
    for every model, negative (noisy black) pixels included."""
    rng = np.random.default_rng(2)
    image = rng.uniform(-0.02, 1.1, (37, 53, 3)).astype(np.float32)
    for method, expand in CORRECTION_METHODS.items():
        fit = fit_correction(
            rng.uniform(0.02, 0.9, (24, 3)), rng.uniform(0.02, 0.9, (24, 3)), method
        )
        expected = expand(image.astype(np.float64)) @ (fit.matrix @ XYZ_TO_REC709.T)
        ours = apply_to_image(fit, image)
        assert ours.dtype == np.float32 and ours.shape == image.shape
        np.testing.assert_allclose(ours, expected, atol=2e-5 * np.abs(expected).max())


def test_d65_white_of_a_perfect_reflector():
    np.testing.assert_allclose(flat_reflectance(1.0) @ xyz_weights_d65(), D65_WHITE_XYZ, atol=2e-3)
    np.testing.assert_allclose(reflectance_to_Lab_d65(flat_reflectance(1.0)), [100, 0, 0], atol=0.1)


def test_root_polynomial_has_the_lowest_limit():
    """The README's model choice: root-polynomial beats 3×3 on held-out swatches everywhere."""
    cc = reflectances_colorchecker()
    _, swatches = reflectances_test_swatches()
    print("\ncamera                illuminant  3x3 mean  root-poly mean  (oracle limit)")
    for camera in measured_camera_names():
        for illuminant in ("D65", "A", "FL11"):
            weights = camera_weights(camera, illuminant)
            white = flat_reflectance(1.0) @ weights
            means = {}
            for method in CORRECTION_METHODS:
                fit = fit_correction(cc @ weights / white, cc @ xyz_weights_d65(), method)
                Lab = XYZ_to_Lab_d65(apply_correction(fit, swatches @ weights / white))
                means[method] = float(
                    np.mean(
                        colour.delta_E(Lab, reflectance_to_Lab_d65(swatches), method="CIE 2000")
                    )
                )
            print(
                f"{camera:21s} {illuminant:10s} {means['linear_3x3']:8.2f} "
                f"{means['root_polynomial_2']:15.2f}"
            )
            assert means["root_polynomial_2"] < means["linear_3x3"]
