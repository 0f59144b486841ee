"""Foreground and background paint of a smear pair, told apart by colour (§3.5.2).

In a cell the paper's colour is the median (paper is most of a cell). Per pixel the
paint's absorbance ``A = −log(rgb / paper)`` — in the narrow-band primaries of Adobe Wide
Gamut RGB, where band-integrated absorbance stays nearly linear in the paint share (in
Rec. 709 an orange/cyan pair reads 0.3 at a true share of 0.55) — is decomposed on the
two paints' pure absorbances, ``A ≈ x a_f + y a_b`` (x, y ≥ 0): subtractive mixing is linear in
absorbance, so ``β = y / (x + y)`` is the share of background paint in the pixel's paint
— the smearing operator where the foreground lies. The two pure paints are the two main
directions of the painted pixels' absorbance; the foreground is the warmer one (the
capture protocol paints the foreground in the warmer colour: red over blue).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from pipeline.colorimetry.colour_science import colour
from pipeline.decode.calibration import REC709_TO_XYZ
from pipeline.errors import ContentError
from pipeline.interactions.region import EmptyCell, largest_piece, pieces_at_least
from pipeline.morphology import fill_holes

ABSORBANCE_BASIS = colour.RGB_COLOURSPACES["Adobe Wide Gamut RGB"].matrix_XYZ_to_RGB @ REC709_TO_XYZ
"""Linear Rec. 709 → Adobe Wide Gamut RGB primaries (no adaptation: only the primaries
matter, absorbance is relative to the paper). Every real paint is positive there."""
PAINTED = 0.5
"""x + y above this: paint (a pure paint at full coverage is 1)."""
FOREGROUND_SHARE = 0.25
"""A pixel whose paint is at least this much foreground paint belongs to F."""


class SeparationError(ContentError):
    """A cell without two distinct paints (or without enough paint at all)."""


@dataclass(frozen=True)
class Separation:
    """F and visible B masks, the share of background paint, the pure paints."""

    foreground: np.ndarray
    background_visible: np.ndarray
    share: np.ndarray
    amount: np.ndarray
    a_fg: np.ndarray
    a_bg: np.ndarray


def log_ratio(rgb: np.ndarray, paper: np.ndarray) -> np.ndarray:
    """``−log(rgb / paper)`` per pixel and channel (ratios clipped at 10⁻³)."""
    return -np.log(np.clip(rgb / np.maximum(paper, 1e-6), 1e-3, None))


def absorbance(rgb: np.ndarray, paper: np.ndarray) -> np.ndarray:
    """:func:`log_ratio` in :data:`ABSORBANCE_BASIS`.

    ``rgb`` and ``paper`` are linear Rec. 709 (the decode stage's output; negative where
    out of gamut).
    """
    return log_ratio(rgb @ ABSORBANCE_BASIS.T, ABSORBANCE_BASIS @ paper)


def cell_absorbance(rgb: np.ndarray, ignore: np.ndarray | None = None) -> np.ndarray:
    """:func:`absorbance` against the cell's paper (its median colour); 0 where ignored."""
    usable = np.ones(rgb.shape[:2], bool) if ignore is None else ~ignore
    A = absorbance(rgb, np.median(rgb[usable], axis=0))
    if ignore is not None:
        A[ignore] = 0.0
    return A


def _two_directions(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The two main absorbance directions of painted pixels (2-means on unit vectors)."""
    norm = np.linalg.norm(A, axis=1)
    unit = A / norm[:, None]
    # Start from the two ends of the directions' main axis (robust to stray pixels).
    centred = unit - unit.mean(axis=0)
    axis = np.linalg.svd(centred[:: max(1, len(unit) // 20000)], full_matrices=False)[2][0]
    along = centred @ axis
    low, high = np.percentile(along, [10, 90])
    centres = np.stack([unit[along <= low].mean(axis=0), unit[along >= high].mean(axis=0)])
    centres /= np.linalg.norm(centres, axis=1, keepdims=True)
    for _ in range(20):
        label = np.argmax(unit @ centres.T, axis=1)
        if np.bincount(label, minlength=2).min() == 0:
            break  # one colour only: said below
        new = np.stack([unit[label == k].mean(axis=0) for k in range(2)])
        new /= np.linalg.norm(new, axis=1, keepdims=True)
        if np.allclose(new, centres):
            break
        centres = new
    label = np.argmax(unit @ centres.T, axis=1)
    smaller = min(int((label == 0).sum()), int((label == 1).sum()))
    if smaller < 0.02 * len(label) or float(centres[0] @ centres[1]) > 0.97:
        raise SeparationError(
            "only one paint colour in the cell (a smear pair needs two paints of distinct hue)"
        )
    pure = []
    for k in range(2):
        own = label == k
        # The paint itself: most unlike the other paint (not a mixture), at full strength
        # (not a thin edge).
        unlike = unit @ centres[1 - k]
        strong = own & (unlike <= np.percentile(unlike[own], 20))
        strong &= norm >= np.percentile(norm[strong], 40)
        pure.append(np.median(A[strong], axis=0))
    return pure[0], pure[1]


def _decompose(A: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares ``x, y ≥ 0`` with ``A ≈ x a + y b`` per pixel (closed form)."""
    xy = A @ np.linalg.pinv(np.stack([a, b], axis=1)).T
    x, y = xy[..., 0], xy[..., 1]
    only_a = np.clip(A @ a / (a @ a), 0, None)  # where the other would be negative
    only_b = np.clip(A @ b / (b @ b), 0, None)
    neg_x, neg_y = x < 0, y < 0
    return (
        np.where(neg_y, only_a, np.where(neg_x, 0.0, x)),
        np.where(neg_x, only_b, np.where(neg_y, 0.0, y)),
    )


def _warmth(absorbance: np.ndarray) -> float:
    """How much more a paint absorbs green and blue than red (red, orange: high)."""
    r, g, b = absorbance / max(float(np.linalg.norm(absorbance)), 1e-9)
    return float(g + b - 2 * r)


def separate(rgb: np.ndarray, ignore: np.ndarray | None, min_px: int) -> Separation:
    """F, visible B and the share of background paint of one smear cell.

    Raises
    ------
    EmptyCell
        (Almost) no paint in the cell.
    SeparationError
        Only one paint colour in the cell.
    """
    A = cell_absorbance(rgb, ignore)
    amount_guess = np.linalg.norm(A, axis=2)
    painted_guess = amount_guess > 0.25
    if painted_guess.sum() < 2 * min_px:
        raise EmptyCell("the cell holds (almost) no paint")
    a, b = _two_directions(A[painted_guess])
    cos = float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))
    if cos > 0.97:
        raise SeparationError(
            f"only one paint colour in the cell (the two paints' absorbances agree, cos {cos:.3f})"
        )
    x, y = _decompose(A, a, b)
    amount = x + y
    painted = amount >= PAINTED
    # The capture protocol paints the foreground in the warmer colour (red over blue): the
    # warmer paint absorbs more green and blue than red.
    if _warmth(a) < _warmth(b):
        a, b, x, y = b, a, y, x
    share = y / np.maximum(amount, 1e-6)
    foreground = painted & (share <= 1 - FOREGROUND_SHARE)
    foreground = fill_holes(ndimage.binary_closing(foreground, iterations=2))
    foreground = largest_piece(foreground)
    if foreground is None:
        raise SeparationError("no foreground stroke found")
    # B's visible paint: its pieces beside F, without the slivers a paint-laden F edge leaves.
    background = pieces_at_least(
        ndimage.binary_opening(painted & ~foreground & (share >= FOREGROUND_SHARE), iterations=2),
        min_px,
    )
    return Separation(foreground, background, np.where(foreground, share, 0.0), amount, a, b)
