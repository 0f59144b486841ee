"""Edge tangent flow (Kang, Lee & Chui 2007) of an exemplar's lightness (dissertation §4.4.2).

The flow is a unit tangent field perpendicular to the image gradient, smoothed so that it
follows coherent edges: each pixel averages the tangents of its neighbours, weighted by the
magnitude weight ``w_m = (1 + tanh(eta (g(y) - g(x)))) / 2`` (stronger edges lead) and the
direction weight ``w_d = |t(x) · t(y)|`` with the sign ``phi`` that aligns opposite
tangents. The filter is applied separably (rows, then columns; Kang et al. 2009), a few
times over; everything is whole-array numpy.
"""

from __future__ import annotations

import cv2
import numpy as np


def _shift(array: np.ndarray, offset: int, axis: int) -> np.ndarray:
    """``array`` moved by ``offset`` px along ``axis``, edges replicated."""
    if offset == 0:
        return array
    n = array.shape[axis]
    index = np.clip(np.arange(n) + offset, 0, n - 1)
    return np.take(array, index, axis=axis)


def edge_tangent_flow(
    lightness: np.ndarray, radius: int = 5, iterations: int = 3, eta: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """The edge tangent flow of a grey image.

    Parameters
    ----------
    lightness
        ``(H, W)`` float image (any scale).
    radius
        Half size of the 1-D smoothing kernel, px.
    iterations
        Number of (row + column) smoothing passes.
    eta
        Steepness of the magnitude weight.

    Returns
    -------
    tangent
        ``(H, W, 2)`` float32 unit vectors ``(tx, ty)`` (0 where there is no edge nearby).
    magnitude
        ``(H, W)`` float32 normalised gradient magnitude in [0, 1].
    """
    image = cv2.GaussianBlur(lightness.astype(np.float32), (0, 0), 1.0)
    gx = cv2.Sobel(image, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(image, cv2.CV_32F, 0, 1, ksize=3)
    magnitude = np.hypot(gx, gy)
    magnitude /= max(float(magnitude.max()), 1e-12)
    norm = np.maximum(np.hypot(gx, gy), 1e-12)
    # Tangent = gradient rotated by 90°; flat pixels start without a direction.
    t = np.stack([-gy / norm, gx / norm], axis=-1) * (magnitude > 1e-3)[..., None]
    for _ in range(iterations):
        for axis in (1, 0):
            total = np.zeros_like(t)
            for k in range(-radius, radius + 1):
                t_k = _shift(t, k, axis)
                g_k = _shift(magnitude, k, axis)
                dot = np.sum(t * t_k, axis=-1)
                weight = np.sign(dot) * np.abs(dot) * 0.5 * (1 + np.tanh(eta * (g_k - magnitude)))
                total += weight[..., None] * t_k
            length = np.linalg.norm(total, axis=-1, keepdims=True)
            # Pixels with no oriented neighbour take any neighbour's direction next pass.
            t = np.where(length > 1e-6, total / np.maximum(length, 1e-12), t)
    return t.astype(np.float32), magnitude.astype(np.float32)
