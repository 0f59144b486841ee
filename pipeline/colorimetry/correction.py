"""Colour-correction models: white-balanced camera RGB → CIE XYZ (D65), fitted on a chart.

Two models sit behind one registry and dispatcher (:data:`CORRECTION_METHODS`,
:func:`fit_correction`, :func:`apply_correction`), in the manner of colour-science's
``delta_E``:

- ``linear_3x3``: a 3×3 matrix.
- ``root_polynomial_2``: Finlayson et al. 2015 root-polynomial of degree 2
  (r, g, b, √rg, √gb, √rb), exposure invariant.

Both are fitted by least squares in XYZ with an exact *white-preserving* constraint: a
perfectly white-balanced neutral maps onto the D65 white axis, so neutrals stay neutral
(docs/architecture.md §2). colour-science's own fitters (``matrix_colour_correction``) have no
such constraint, which is why the solve is written here (a 3-line KKT system).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pipeline.colorimetry.spectra import D65_WHITE_XYZ


def _as_float(rgb: np.ndarray) -> np.ndarray:
    """Float view of ``rgb`` (float32 stays float32, so image-sized work stays cheap)."""
    rgb = np.asarray(rgb)
    return rgb if rgb.dtype in (np.float32, np.float64) else rgb.astype(np.float64)


def expand_linear(rgb: np.ndarray) -> np.ndarray:
    """Terms of the 3×3 model: ``(..., 3) -> (..., 3)``."""
    return _as_float(rgb)


def expand_root_polynomial_2(rgb: np.ndarray) -> np.ndarray:
    """Terms of the degree-2 root-polynomial model: ``(..., 3) -> (..., 6)``."""
    rgb = _as_float(rgb)
    pos = np.maximum(rgb, 0.0)
    r, g, b = pos[..., 0], pos[..., 1], pos[..., 2]
    cross = np.stack([np.sqrt(r * g), np.sqrt(g * b), np.sqrt(r * b)], axis=-1)
    return np.concatenate([rgb, cross], axis=-1)


CORRECTION_METHODS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "linear_3x3": expand_linear,
    "root_polynomial_2": expand_root_polynomial_2,
}
"""Registry of correction models: name → term expansion."""


@dataclass(frozen=True)
class ColourCorrection:
    """A fitted correction: ``XYZ = expand(rgb) @ matrix``."""

    method: str
    matrix: np.ndarray

    def to_json(self) -> dict:
        """JSON-serialisable form (method and matrix rows)."""
        return {"method": self.method, "matrix": np.round(self.matrix, 10).tolist()}


def fit_correction(
    rgb: np.ndarray,
    XYZ: np.ndarray,
    method: str = "root_polynomial_2",
    white_XYZ: np.ndarray = D65_WHITE_XYZ,
) -> ColourCorrection:
    """Fit a white-preserving correction from white-balanced camera RGB to XYZ.

    Parameters
    ----------
    rgb
        ``(N, 3)`` white-balanced, exposure-normalised camera RGB of the chart patches
        (a perfect white reads (1, 1, 1)).
    XYZ
        ``(N, 3)`` reference XYZ of the same patches (Y_white = 1).
    method
        A key of :data:`CORRECTION_METHODS`.
    white_XYZ
        Where (1, 1, 1) must map exactly.

    Returns
    -------
    ColourCorrection

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> rgb = rng.uniform(0.05, 0.9, (24, 3))
    >>> M = np.array([[0.5, 0.3, 0.1], [0.3, 0.6, 0.1], [0.15, 0.1, 0.9]])
    >>> XYZ = rgb @ M
    >>> fit = fit_correction(rgb, XYZ, "linear_3x3", white_XYZ=np.ones(3) @ M)
    >>> bool(np.allclose(fit.matrix, M))
    True
    """
    expand = CORRECTION_METHODS[method]
    E = expand(rgb)
    e_w = expand(np.ones(3))
    n_terms = E.shape[1]
    kkt = np.zeros((n_terms + 1, n_terms + 1))
    kkt[:n_terms, :n_terms] = E.T @ E
    kkt[:n_terms, n_terms] = e_w
    kkt[n_terms, :n_terms] = e_w
    rhs = np.vstack([E.T @ np.asarray(XYZ, dtype=np.float64), np.asarray(white_XYZ)[None, :]])
    solution = np.linalg.solve(kkt, rhs)
    return ColourCorrection(method=method, matrix=solution[:n_terms])


def apply_correction(correction: ColourCorrection, rgb: np.ndarray) -> np.ndarray:
    """XYZ of white-balanced camera RGB ``(..., 3)`` under a fitted correction."""
    return CORRECTION_METHODS[correction.method](rgb) @ correction.matrix


def invert_correction(
    correction: ColourCorrection, XYZ: np.ndarray, iterations: int = 30
) -> np.ndarray:
    """White-balanced camera RGB ``(m, 3)`` that ``correction`` maps onto ``XYZ`` ``(m, 3)``.

    Newton's method on all colours at once, with central-difference Jacobians of the
    term expansion (any registered model), from the 3×3 solution of the linearised model
    at neutral (for the root-polynomial, √(xy) ≈ (x + y) / 2). Lets a later stage recover
    the camera's responses from a decoded (corrected) image, e.g. to correct them again
    with a better model (:mod:`pipeline.charts.paint_correction`).

    Examples
    --------
    >>> rng = np.random.default_rng(1)
    >>> rgb = rng.uniform(0.02, 0.9, (24, 3))
    >>> fit = fit_correction(rgb, rgb @ np.array([[0.5, 0.3, 0.1], [0.3, 0.6, 0.1],
    ...                                          [0.15, 0.1, 0.9]]) + 0.01 * rgb**2)
    >>> back = invert_correction(fit, apply_correction(fit, rgb))
    >>> bool(np.allclose(back, rgb, atol=1e-9))
    True
    """
    XYZ = np.asarray(XYZ, np.float64).reshape(-1, 3)
    expand, M = CORRECTION_METHODS[correction.method], correction.matrix
    rgb = XYZ @ np.linalg.inv(_jacobian(expand, M, np.ones((1, 3)))[0])
    for _ in range(iterations):
        rgb = np.maximum(rgb, 1e-9)
        residual = expand(rgb) @ M - XYZ
        J = _jacobian(expand, M, rgb)
        delta = np.linalg.solve(np.transpose(J, (0, 2, 1)), residual[..., None])[..., 0]
        rgb = rgb - delta
        if np.abs(delta).max() < 1e-13:
            break
    return rgb


def _jacobian(expand: Callable[[np.ndarray], np.ndarray], M: np.ndarray, rgb: np.ndarray):
    """``d XYZ / d rgb`` ``(m, 3 rgb, 3 XYZ)`` of ``expand(rgb) @ M``, central differences."""
    step = 1e-7 * np.maximum(np.abs(rgb), 1e-3)
    columns = []
    for k in range(3):
        e = np.zeros(3)
        e[k] = 1.0
        h = step[:, k : k + 1]
        columns.append((expand(rgb + h * e) - expand(rgb - h * e)) @ M / (2 * h))
    return np.stack(columns, axis=1)
