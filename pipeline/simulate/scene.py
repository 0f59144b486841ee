"""The photographed sheet as a spectral scene, integrated to camera RGB.

Every surface on the sheet has a reflectance spectrum (paper, ink, reference cards, test
swatches, ColorChecker patches, paint layers). Camera RGB is linear in reflectance, so the
scene is composed in camera space: ``rgb = reflectance @ W`` with
``W = illuminant × camera sensitivities`` (:func:`pipeline.colorimetry.spectra.camera_weights`),
and partial coverage mixes reflectances by area (docs/architecture.md §2).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from pipeline.capture.sheet import (
    GREY_REFLECTANCE,
    NEUTRAL_RAMP,
    WHITE_REFLECTANCE,
    Rect,
    SheetLayout,
    rect_coverage,
    render_ink,
)
from pipeline.colorimetry.spectra import (
    WAVELENGTHS_NM,
    flat_reflectance,
    reflectance_to_Lab_d65,
    reflectances_colorchecker,
    reflectances_test_swatches,
)
from pipeline.simulate.media import DENSITY_LEVELS, Medium, StrokeRaster

INK_REFLECTANCE = 0.04
TABLE_REFLECTANCE = 0.12


PAPER_COLOURS = ("bright", "cream")


def paper_reflectance(colour_name: str = "bright") -> np.ndarray:
    """The sheet's paper: ``bright``, a slightly warm drawing paper without optical
    brighteners (D65 Lab ≈ 93, 0, 1), or ``cream`` (≈ 94, −3, 11: it absorbs the blues).

    Raises
    ------
    ValueError
        Another name.
    """
    if colour_name == "bright":
        return 0.80 + 0.06 * (WAVELENGTHS_NM - 380.0) / 400.0
    if colour_name == "cream":
        return 0.62 + 0.25 / (1.0 + np.exp(-(WAVELENGTHS_NM - 470.0) / 25.0))
    raise ValueError(f"unknown paper colour {colour_name!r}; choose one of {PAPER_COLOURS}")


@dataclass(frozen=True)
class Surface:
    """A flat patch on the sheet with a known spectrum (and so a known D65 Lab)."""

    name: str
    role: str
    rect_mm: Rect
    reflectance: np.ndarray

    def to_truth(self) -> dict:
        """The truth record of the patch."""
        return {
            "name": self.name,
            "role": self.role,
            "rect_mm": [round(v, 6) for v in self.rect_mm],
            "lab_d65": np.round(reflectance_to_Lab_d65(self.reflectance), 6).tolist(),
            "reflectance": np.round(self.reflectance, 6).tolist(),
        }


def sheet_surfaces(
    sheet: SheetLayout, swatch_indices: np.ndarray, colorchecker: bool
) -> list[Surface]:
    """The reference cards, neutral ramp, test swatches and (optional) ColorChecker.

    Roles: ``white_ref`` and ``grey_ref`` (may set white balance), ``neutral_test`` (never
    used to set white balance), ``colorchecker`` (may fit colour correction) and
    ``test_swatch`` (never used for any fitting).
    """
    surfaces = [
        Surface("white", "white_ref", sheet.white_patch, flat_reflectance(WHITE_REFLECTANCE)),
        Surface("grey18", "grey_ref", sheet.grey_patch, flat_reflectance(GREY_REFLECTANCE)),
    ]
    surfaces += [
        Surface(f"ramp{k}", "neutral_test", rect, flat_reflectance(value))
        for k, (rect, value) in enumerate(zip(sheet.neutral_ramp, NEUTRAL_RAMP, strict=True))
    ]
    names, spectra = reflectances_test_swatches()
    surfaces += [
        Surface(names[i], "test_swatch", rect, spectra[i])
        for rect, i in zip(sheet.swatches, swatch_indices, strict=True)
    ]
    if colorchecker:
        surfaces += [
            Surface(f"cc{k + 1:02d}", "colorchecker", rect, spectrum)
            for k, (rect, spectrum) in enumerate(
                zip(sheet.colorchecker_patches, reflectances_colorchecker(), strict=True)
            )
        ]
    return surfaces


class PaintedPatch(Protocol):
    """A patch whose reflectance varies with local paint thickness (a chart cell, glare).

    ``spectra[k]`` is the reflectance at thickness scale ``scales[k]``; :meth:`fields`
    gives, over a raster window, the local thickness scale and how much of each pixel the
    patch covers.
    """

    rect_mm: Rect
    scales: np.ndarray
    spectra: np.ndarray

    def fields(
        self, window: tuple[slice, slice], cover: np.ndarray, px_per_mm: float
    ) -> tuple[np.ndarray, np.ndarray]: ...


def _blend(target: np.ndarray, cover: np.ndarray, layer: np.ndarray) -> None:
    """``target += cover · (layer − target)`` in place, one channel at a time.

    ``target`` is ``(h, w, 3)``, ``cover`` ``(h, w)``, ``layer`` ``(3,)`` or ``(h, w, 3)``.
    Per channel, no temporary is as large as the scene: fresh memory is what a whole-sheet
    render mostly pays for (page faults), and the values are the same.
    """
    for k in range(target.shape[-1]):
        plane = target[..., k]
        plane += cover * (layer[..., k] - plane)


def render_scene(
    sheet: SheetLayout,
    surfaces: list[Surface],
    strokes: list[tuple[StrokeRaster, Rect, Medium]],
    weights: np.ndarray,
    px_per_mm: float,
    paper_texture: np.ndarray,
    painted: Sequence[PaintedPatch] = (),
    paper: np.ndarray | None = None,
) -> np.ndarray:
    """Camera RGB of the sheet under the capture light, noise-free, at ``px_per_mm``.

    Parameters
    ----------
    sheet
        Layout of the printed sheet.
    surfaces
        Flat patches laid on it.
    strokes
        Rendered strokes with the mm window each was rendered into, and their medium.
    weights
        ``(n_wavelengths, 3)`` reflectance → camera RGB.
    px_per_mm
        Scene resolution.
    paper_texture
        ``(H, W)`` multiplicative achromatic paper texture (≈ 1).
    painted
        Patches of varying thickness, painted last (chart cells, then glare).
    paper
        The paper's reflectance (default: :func:`paper_reflectance`).

    Returns
    -------
    ``(H, W, 3)`` float32
    """
    paper = paper_reflectance() if paper is None else paper
    rgb_paper = (paper @ weights).astype(np.float32)
    shape = paper_texture.shape
    scene = np.empty((*shape, 3), np.float32)
    for k in range(3):
        np.multiply(paper_texture, rgb_paper[k], out=scene[..., k])
    for surface in surfaces:
        window, cover = rect_coverage(surface.rect_mm, px_per_mm, shape)
        _blend(scene[window], cover, (surface.reflectance @ weights).astype(np.float32))
    ink = render_ink(sheet, px_per_mm)
    _blend(scene, ink, (flat_reflectance(INK_REFLECTANCE) @ weights).astype(np.float32))
    for raster, window_mm, medium in strokes:
        lut = (medium.layer_reflectance(paper) @ weights).astype(np.float32)
        r0, c0 = round(window_mm[1] * px_per_mm), round(window_mm[0] * px_per_mm)
        h, w = raster.coverage.shape
        layer = np.stack(
            [np.interp(raster.density, DENSITY_LEVELS, lut[:, k]) for k in range(3)], axis=-1
        )
        if medium.glaze:
            # A glaze filters what lies beneath it, paper texture included.
            layer *= scene[r0 : r0 + h, c0 : c0 + w] / rgb_paper
        _blend(scene[r0 : r0 + h, c0 : c0 + w], raster.coverage, layer)
    for patch in painted:
        window, cover = rect_coverage(patch.rect_mm, px_per_mm, shape)
        scale, cover = patch.fields(window, cover, px_per_mm)
        lut = (patch.spectra @ weights).astype(np.float32)
        layer = np.stack([np.interp(scale, patch.scales, lut[:, k]) for k in range(3)], axis=-1)
        _blend(scene[window], cover, layer)
    return scene
