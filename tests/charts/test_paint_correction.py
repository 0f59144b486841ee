"""The paint-aware colour correction of chart cells: the light, the correction, refusals."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.charts.extract import ChartGrid
from pipeline.charts.paint_correction import (
    _white_balanced,
    estimate_light,
    fit_paint_correction,
    paint_corrected_Lab,
    paper_from_substrate,
)
from pipeline.charts.stage import paint_correction_refused
from pipeline.colorimetry.colour_science import colour
from pipeline.colorimetry.correction import apply_correction, fit_correction
from pipeline.colorimetry.spectra import (
    WAVELENGTHS_NM,
    XYZ_to_Lab_d65,
    reflectance_to_Lab_d65,
    reflectances_colorchecker,
    to_wavelength_grid,
    xyz_weights_d65,
)
from pipeline.pigment.km import layer_reflectance
from pipeline.pigment.paints import DEFAULT_PAINTS_CSV, PRIMARIES, read_paints
from pipeline.simulate.scene import paper_reflectance

PAINTS = DEFAULT_PAINTS_CSV
NIKON = "Nikon 5100 (NPL)"


@pytest.mark.parametrize("illuminant", ["D65", "A", "FL11", "FL2", "LED-B3"])
def test_the_light_is_recognised_from_a_noisy_colorchecker(illuminant):
    """1 % noise per patch and a white balance 10 % off: the same light, gains recovered."""
    rng = np.random.default_rng(len(illuminant))
    gains = np.array([1.1, 1.0, 0.93])
    clean = _white_balanced(reflectances_colorchecker(), NIKON, illuminant)
    observed = clean * gains * rng.normal(1.0, 0.01, clean.shape)
    light = estimate_light(NIKON, observed)
    assert light.illuminant == illuminant
    assert np.allclose(light.gains, gains, rtol=0.01)
    assert light.residual < 0.02


CREAM = np.clip(0.62 + 0.25 / (1 + np.exp(-(WAVELENGTHS_NM - 470) / 25)), 0, 1)
"""A cream paper: Lab ≈ (94, -3, 11), against the simulator's (93, 0, 1)."""


def _chart_reflectances(seed: int, thickness: float, paints, paper: np.ndarray) -> np.ndarray:
    """A §5.4 chart's cells on ``paper`` (as the chart simulator paints it); the last is
    the bare paper."""
    K = to_wavelength_grid(paints.K, paints.wavelengths_nm)
    S = to_wavelength_grid(paints.S, paints.wavelengths_nm)
    c = np.random.default_rng(seed).dirichlet(np.full(len(PRIMARIES), 0.7), 8)
    base = layer_reflectance(c @ K, c @ S, thickness, paper)
    over = layer_reflectance((c @ K)[None], (c @ S)[None], thickness, base[:, None])
    return np.concatenate([base, over.reshape(-1, base.shape[-1]), paper[None]])


@pytest.mark.parametrize("paper_name", ["simulator's paper", "cream paper"])
def test_paint_correction_beats_the_colorchecker_fit_on_noise_free_cells(paper_name):
    """Noise-free Nikon responses of thick and thin charts under D65, on the simulator's
    paper and on a cream one: the paint-aware correction (its paper read off the bare-paper
    cell) is within 0.4 / 1.5 ΔE2000 (mean / max); the ColorChecker fit is not."""
    paper = {"simulator's paper": paper_reflectance(), "cream paper": CREAM}[paper_name]
    paints = read_paints(PAINTS).select(PRIMARIES)
    cc = reflectances_colorchecker()
    light = estimate_light(NIKON, _white_balanced(cc, NIKON, "D65"))
    colorchecker_fit = fit_correction(
        _white_balanced(cc, NIKON, "D65"), cc @ xyz_weights_d65(), "root_polynomial_2"
    )
    print(f"\nnoise-free Nikon D65, {paper_name}, ΔE2000 mean / max: paint-aware | ColorChecker")
    for thickness in (0.25, 0.75):
        reflectance = np.concatenate(
            [_chart_reflectances(s, thickness, paints, paper) for s in (1, 2)]
        )
        truth = reflectance_to_Lab_d65(reflectance)
        rgb = _white_balanced(reflectance, NIKON, "D65")
        read_paper = paper_from_substrate(rgb[-1], NIKON, light)
        correction = fit_paint_correction(paints, NIKON, "D65", read_paper)
        ours = colour.delta_E(paint_corrected_Lab(correction, light, rgb), truth, "CIE 2000")
        fitted = XYZ_to_Lab_d65(apply_correction(colorchecker_fit, rgb))
        theirs = colour.delta_E(fitted, truth, "CIE 2000")
        print(
            f"  h = {thickness}: {ours.mean():.2f} / {ours.max():.2f} | "
            f"{theirs.mean():.2f} / {theirs.max():.2f}"
        )
        assert ours.mean() <= 0.4 and ours.max() <= 1.5
        assert theirs.mean() > 1.0


def test_the_correction_is_refused_with_a_reason():
    """Unknown camera, no ColorChecker, a ColorChecker grid, no paints: each says why."""
    sheet = ChartGrid(9, 9, np.eye(3), "sheet")
    meta = {"camera": {"model": NIKON}, "colour_correction": {"colorchecker_rgb": []}}
    paints = object()
    assert paint_correction_refused(meta, sheet, paints) is None
    canon = {**meta, "camera": {"model": "Canon EOS 550D"}}
    assert "'Canon EOS 550D' are not known" in paint_correction_refused(canon, sheet, paints)
    matrix_only = {**meta, "colour_correction": {"source": "camera_matrix"}}
    assert "no ColorChecker" in paint_correction_refused(matrix_only, sheet, paints)
    checker = ChartGrid(4, 6, np.eye(3), "colorchecker")
    assert "not painted" in paint_correction_refused(meta, checker, paints)
    assert "--paints" in paint_correction_refused(meta, sheet, None)
