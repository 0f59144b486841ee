"""Painted colour-compositing charts for the capture simulator (dissertation §5.4).

N base paints, each a random mixture of the five primaries of
:data:`pipeline.pigment.paints.PRIMARIES` (measured K and S), are painted as an
``(N + 1) × (N + 1)`` grid (:mod:`pipeline.capture.chart_grid`) on the chart sheet's paper:
cell ``(i, 0)`` is paint i alone, ``(0, j)`` paint j alone, ``(i, j)`` paint j glazed over
paint i, ``(0, 0)`` bare paper. Layers follow Kubelka–Munk (Eq. 5.1) at a nominal
thickness; as by hand, the thickness varies inside a cell (smooth ±5 % streaks) and paint
pools at the cell edges (thicker, darker). The truth is each cell's D65 CIELAB at the
nominal thickness. A *glare* spot (a specular highlight brighter than any diffuse white)
can be laid over one cell to clip it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from pipeline.capture.chart_grid import chart_cells_mm
from pipeline.capture.sheet import Rect
from pipeline.colorimetry.spectra import (
    flat_reflectance,
    reflectance_to_Lab_d65,
    to_wavelength_grid,
)
from pipeline.pigment.km import layer_reflectance
from pipeline.pigment.paints import PRIMARIES, Paints

SCALES = np.linspace(0.5, 1.9, 15)
"""Thickness scales at which each cell's spectrum is tabulated (1 = nominal)."""
STREAK_STD = 0.05
STREAK_SIGMA_MM = 2.5
POOLING = 0.3
"""Extra thickness at a cell's edge, decaying over :data:`POOLING_MM`."""
POOLING_MM = 0.8
GLARE_REFLECTANCE = 8.0
"""A specular highlight: far brighter than a perfect white diffuser, so it clips."""


@dataclass(frozen=True)
class ChartCell:
    """One painted cell (a :class:`pipeline.simulate.scene.PaintedPatch`)."""

    row: int
    col: int
    rect_mm: Rect
    spectra: np.ndarray = field(repr=False)
    nominal: np.ndarray = field(repr=False)
    seed: int = 0
    scales: np.ndarray = field(default_factory=lambda: SCALES, repr=False)

    def fields(
        self, window: tuple[slice, slice], cover: np.ndarray, px_per_mm: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Thickness scale (streaks + edge pooling) and coverage over ``window``."""
        rows, cols = window
        y = (np.arange(rows.start, rows.stop) + 0.5) / px_per_mm
        x = (np.arange(cols.start, cols.stop) + 0.5) / px_per_mm
        x0, y0, x1, y1 = self.rect_mm
        edge = np.minimum.outer(np.minimum(y - y0, y1 - y), np.minimum(x - x0, x1 - x))
        rng = np.random.default_rng(self.seed)
        noise = cv2.GaussianBlur(
            rng.standard_normal(cover.shape).astype(np.float32),
            (0, 0),
            STREAK_SIGMA_MM * px_per_mm,
        )
        noise *= STREAK_STD / max(float(noise.std()), 1e-9)
        scale = 1.0 + noise + POOLING * np.exp(-np.maximum(edge, 0.0) / POOLING_MM)
        return scale, cover


@dataclass(frozen=True)
class Glare:
    """A specular highlight (Gaussian) centred on a point of the sheet."""

    centre_mm: tuple[float, float]
    sigma_mm: float = 2.5
    scales: np.ndarray = field(default_factory=lambda: np.array([0.0, 1.0]), repr=False)
    spectra: np.ndarray = field(
        default_factory=lambda: np.stack([flat_reflectance(GLARE_REFLECTANCE)] * 2), repr=False
    )

    @property
    def rect_mm(self) -> Rect:
        x, y = self.centre_mm
        r = 3.0 * self.sigma_mm
        return (x - r, y - r, x + r, y + r)

    def fields(
        self, window: tuple[slice, slice], cover: np.ndarray, px_per_mm: float
    ) -> tuple[np.ndarray, np.ndarray]:
        rows, cols = window
        y = (np.arange(rows.start, rows.stop) + 0.5) / px_per_mm - self.centre_mm[1]
        x = (np.arange(cols.start, cols.stop) + 0.5) / px_per_mm - self.centre_mm[0]
        blob = np.exp(-np.add.outer(y * y, x * x) / (2.0 * self.sigma_mm**2))
        return np.ones_like(blob), np.minimum(1.0, 1.6 * blob) * cover


def painted_chart(
    area: Rect,
    paints: Paints,
    n: int,
    thickness: float,
    chart_seed: int,
    paper: np.ndarray,
    rng: np.random.Generator,
) -> tuple[list[ChartCell], dict]:
    """The cells of a painted N-paint chart in ``area`` and its truth record.

    Parameters
    ----------
    area
        The chart sheet's cell (mm).
    paints
        Measured K, S (any wavelength grid; resampled to the simulator's).
    n, thickness
        Number of base paints; nominal layer thickness in the data's units.
    chart_seed
        Seeds the paint mixtures (the same seed gives the same chart under any light).
    paper
        Substrate reflectance on the simulator's grid.
    rng
        Seeds the hand-painted variation.
    """
    primaries = paints.select(PRIMARIES)
    concentrations = np.random.default_rng(chart_seed).dirichlet(np.full(len(PRIMARIES), 0.7), n)
    K = to_wavelength_grid(concentrations @ primaries.K, paints.wavelengths_nm)
    S = to_wavelength_grid(concentrations @ primaries.S, paints.wavelengths_nm)
    h = thickness * SCALES[:, None, None]  # (levels, 1, 1)
    base = layer_reflectance(K[None], S[None], h, paper[None, None])  # (levels, N, L)
    over = layer_reflectance(K[None, None], S[None, None], h[..., None], base[:, :, None])
    nominal_base = layer_reflectance(K, S, thickness, paper)
    nominal_over = layer_reflectance(K[None], S[None], thickness, nominal_base[:, None])
    cells, records = [], []
    for row, col, rect in chart_cells_mm(area, n):
        if row == 0 and col == 0:
            continue  # bare paper: nothing painted
        if col == 0 or row == 0:
            k = row + col - 1
            spectra, nominal = base[:, k], nominal_base[k]
        else:
            spectra, nominal = over[:, row - 1, col - 1], nominal_over[row - 1, col - 1]
        cells.append(ChartCell(row, col, rect, spectra, nominal, int(rng.integers(2**31))))
        records.append(
            {
                "row": row,
                "col": col,
                "rect_mm": [round(v, 6) for v in rect],
                "lab_d65": np.round(reflectance_to_Lab_d65(nominal), 6).tolist(),
                "reflectance": np.round(nominal, 6).tolist(),
            }
        )
    lab = {(r["row"], r["col"]): r["lab_d65"] for r in records}
    truth = {
        "n": n,
        "thickness": thickness,
        "chart_seed": chart_seed,
        "concentrations": np.round(concentrations, 9).tolist(),
        "primaries": list(PRIMARIES),
        "substrate_lab_d65": np.round(reflectance_to_Lab_d65(paper), 6).tolist(),
        "substrate_reflectance": np.round(paper, 6).tolist(),
        "B": [lab[(i, 0)] for i in range(1, n + 1)],
        "C": [[lab[(i, j)] for j in range(1, n + 1)] for i in range(1, n + 1)],
        "cells": records,
    }
    return cells, truth
