"""The matching feature of every spine sample (dissertation §3.6.1, Eq. 3.1–3.4).

Part of the library format: the precompute stage stores it per exemplar sample and the
runtime computes the same for a query, so both import it from here (numpy only).

``F_i = {S_i, w E_i}``: the shape feature ``S_i`` is 2n + 1 = 15 taps of triangle-filtered
turning angle ``Θ_j`` and thickness ``Λ_j`` (7 history, the sample itself, 7 future), the
end feature ``E_i = (x⁻, x⁺)`` with ``x⁻ = min(1, sqrt(d / d_h))`` (d the arc length to the
start, d_h the history window's length) and likewise ``x⁺`` to the end; ``w = 0.5`` →
32 values. Turning angles and thicknesses do not change under rotation or translation, so
neither does the feature.

Triangle taps (§2.5.1): tap ``m`` is centred ``OFFSETS[m]`` samples from ``i``; its
triangle runs from the centre of the tap before it to the centre of the tap after it, so
every sample's weights over the taps sum to one; widths grow with distance from ``i``.
Samples beyond the stroke's ends are left out of a triangle; a triangle with none left
gives 0.
"""

from __future__ import annotations

import numpy as np

TAPS = 7
OFFSETS = np.array([0, 1, 2, 4, 6, 9, 13, 18])
"""Centre of tap m (m = 0..7) in samples from the current one; growth ≈ 1.4× per tap."""
END_WEIGHT = 0.5
N_FEATURES = 2 * (2 * TAPS + 1) + 2


def turning_angles(samples: np.ndarray) -> np.ndarray:
    """Signed turning angle θ_k at each sample (Eq. 3.1–3.3): + when turning left on screen."""
    v = np.diff(samples, axis=0)
    v = np.vstack([np.zeros((1, 2)), v])  # v_0 = 0
    a, b = v[:-1], v[1:]  # v_k, v_{k+1}
    cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    dot = (a * b).sum(axis=1)
    theta = np.arctan2(cross, dot)
    theta[np.linalg.norm(a, axis=1) < 1e-12] = 0.0
    # Image y points down: a left turn on screen has a negative cross product.
    return np.concatenate([-theta, [0.0]])


def thickness(samples: np.ndarray, left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """λ_k = |x_k − l_k| + |x_k − r_k| (Eq. 3.4), px."""
    return np.linalg.norm(samples - left, axis=1) + np.linalg.norm(samples - right, axis=1)


def _tap_weights(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Weights ``(n, 15, n)``: tap j of sample i as a weighted average of samples k."""
    centres = np.concatenate([-OFFSETS[:0:-1], OFFSETS])  # -18..18, 15 taps
    lo = np.concatenate([[centres[0] - (centres[1] - centres[0])], centres[:-1]])
    hi = np.concatenate([centres[1:], [centres[-1] + (centres[-1] - centres[-2])]])
    # d[i, t, k] = k - (i + c_t): where sample k sits relative to tap t's centre.
    d = (np.arange(n)[None, None, :] - np.arange(n)[:, None, None] - centres[None, :, None]).astype(
        np.float64
    )
    rise = np.clip(1 + d / np.maximum(centres - lo, 1)[None, :, None], 0, 1) * (d <= 0)
    fall = np.clip(1 - d / np.maximum(hi - centres, 1)[None, :, None], 0, 1) * (d > 0)
    weights = rise + fall
    total = weights.sum(axis=2, keepdims=True)
    return np.where(total > 0, weights / np.maximum(total, 1e-12), 0.0), centres


def matching_features(samples: np.ndarray, left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """``(n, 32)`` float64: 15 filtered turning angles, 15 filtered thicknesses, 2 end features."""
    n = len(samples)
    weights, _ = _tap_weights(n)
    theta = weights @ turning_angles(samples)
    lam = weights @ thickness(samples, left, right)
    step = np.linalg.norm(np.diff(samples, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(step)])
    window = OFFSETS[-1] * (np.median(step) if len(step) else 1.0)
    ends = np.stack(
        [np.minimum(1, np.sqrt(s / window)), np.minimum(1, np.sqrt((s[-1] - s) / window))], axis=1
    )
    return np.concatenate([theta, lam, END_WEIGHT * ends], axis=1)
