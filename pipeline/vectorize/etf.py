"""Edge tangent flow (Kang, Lee & Chui 2007) of an exemplar's lightness (dissertation §4.4.2).

The flow is a unit tangent field perpendicular to the image gradient, smoothed so that it
follows coherent edges: each pixel averages the tangents of its neighbours, weighted by the
magnitude weight ``w_m = (1 + tanh(eta (g(y) - g(x)))) / 2`` (stronger edges lead) and the
direction weight ``w_d = |t(x) · t(y)|`` with the sign ``phi`` that aligns opposite
tangents. The filter is applied separably (rows, then columns; Kang et al. 2009), a few
times over, in compiled code (numba; the numpy version took 0.6 s on a 512² exemplar,
the first compiled one with a tanh per tap 0.34 s).
"""

from __future__ import annotations

import cv2
import numba
import numpy as np


@numba.njit(cache=True)
def _etf_rows(tx, ty, lead, radius):
    """One 1-D smoothing pass along the rows (C-contiguous inputs), edges replicated.

    ``t_new(x) ∝ Σ_y (t(x)·t(y)) w_m(x, y) t(y)``: the signed dot product is Kang's
    ``φ w_d``; ``w_m = (1 + tanh(η (g(y) − g(x)))) / 2 = e_y / (e_y + e_x)`` with
    ``lead = e = exp(2 η g)`` computed once per pixel instead of a tanh per tap.
    """
    h, w = tx.shape
    out_x = np.empty_like(tx)
    out_y = np.empty_like(ty)
    for r in range(h):
        for c in range(w):
            x0, y0, e0 = tx[r, c], ty[r, c], lead[r, c]
            sx = 0.0
            sy = 0.0
            for k in range(-radius, radius + 1):
                cc = min(max(c + k, 0), w - 1)
                x1, y1, e1 = tx[r, cc], ty[r, cc], lead[r, cc]
                weight = (x0 * x1 + y0 * y1) * e1 / (e0 + e1)
                sx += weight * x1
                sy += weight * y1
            length = np.sqrt(sx * sx + sy * sy)
            if length > 1e-6:
                out_x[r, c] = sx / length
                out_y[r, c] = sy / length
            else:
                # No oriented neighbour: keep the direction (or its absence) for the next pass.
                out_x[r, c] = x0
                out_y[r, c] = y0
    return out_x, out_y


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
    tx, ty = np.ascontiguousarray(t[..., 0]), np.ascontiguousarray(t[..., 1])
    # The magnitude weight's exponentials, once (g <= 1, so e <= exp(2 eta) stays finite).
    lead = np.exp(2.0 * eta * magnitude).astype(np.float32)
    lead_t = np.ascontiguousarray(lead.T)
    for _ in range(iterations):
        tx, ty = _etf_rows(tx, ty, lead, radius)
        # The column pass is the row pass on the transposed (contiguous) fields.
        tx, ty = _etf_rows(np.ascontiguousarray(tx.T), np.ascontiguousarray(ty.T), lead_t, radius)
        tx, ty = np.ascontiguousarray(tx.T), np.ascontiguousarray(ty.T)
    t = np.stack([tx, ty], axis=-1)
    return t.astype(np.float32), magnitude.astype(np.float32)
