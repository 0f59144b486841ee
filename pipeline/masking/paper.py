"""Paper white per capture: a smooth flat field of the blank paper (docs/architecture.md §3).

The mask stage divides luminance by this field, so uneven light (a lamp to one side, a
scanner's falloff) does not leak into the alpha matte.
"""

from __future__ import annotations

import cv2
import numpy as np

LUMINANCE_REC709 = np.array([0.2126, 0.7152, 0.0722], np.float32)
"""Relative luminance Y of linear Rec.709 RGB (what the decode stage writes)."""


def luminance(rgb: np.ndarray) -> np.ndarray:
    """Relative luminance of a linear Rec.709 image ``(H, W, 3)`` → ``(H, W)`` float32."""
    return np.ascontiguousarray(rgb[..., :3], dtype=np.float32) @ LUMINANCE_REC709


def _block_quantile(values: np.ndarray, block: int, q: float) -> np.ndarray:
    """The ``q`` quantile of each ``block × block`` tile (edge tiles padded by replication)."""
    h, w = values.shape
    hb, wb = -(-h // block), -(-w // block)
    padded = np.pad(values, ((0, hb * block - h), (0, wb * block - w)), mode="edge")
    tiles = padded.reshape(hb, block, wb, block).transpose(0, 2, 1, 3).reshape(hb, wb, -1)
    return np.quantile(tiles, q, axis=2).astype(np.float32)


def _normalised_blur(values: np.ndarray, valid: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian blur of ``values`` over the ``valid`` cells only (normalised convolution)."""
    weight = cv2.GaussianBlur(
        valid.astype(np.float32), (0, 0), sigma, borderType=cv2.BORDER_REFLECT
    )
    blurred = cv2.GaussianBlur(
        np.where(valid, values, 0.0).astype(np.float32),
        (0, 0),
        sigma,
        borderType=cv2.BORDER_REFLECT,
    )
    return blurred / np.maximum(weight, 1e-6)


def paper_field(
    Y: np.ndarray,
    px_per_mm: float,
    *,
    block_mm: float = 4.0,
    smooth_blocks: float = 1.5,
    reject: float = 0.9,
    iterations: int = 3,
) -> np.ndarray:
    """Luminance of the bare paper at every pixel, smooth and unaffected by the strokes.

    Each ``block_mm`` tile votes its 90 % luminance quantile (paper, unless the tile lies
    inside a stroke); tiles darker than ``reject`` × the current estimate are discarded and
    the rest smoothed by normalised convolution, a few times over.

    Parameters
    ----------
    Y
        ``(H, W)`` linear luminance.
    px_per_mm
        Image resolution.

    Returns
    -------
    ``(H, W)`` float32, > 0.
    """
    block = max(4, round(block_mm * px_per_mm))
    votes = _block_quantile(Y, block, 0.9)
    valid = votes > reject * np.median(votes)
    for _ in range(iterations):
        estimate = _normalised_blur(votes, valid, smooth_blocks)
        valid = votes > reject * estimate
    estimate = _normalised_blur(votes, valid, smooth_blocks)
    h, w = Y.shape
    # Tile centres sit at (k + 0.5) * block; map pixels onto that lattice.
    full = cv2.resize(
        estimate,
        (estimate.shape[1] * block, estimate.shape[0] * block),
        interpolation=cv2.INTER_LINEAR,
    )[:h, :w]
    return np.maximum(full, 1e-4).astype(np.float32)
