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


def _tap_kernels() -> list[tuple[int, np.ndarray]]:
    """Per tap: its first offset from the sample and its triangle weights over the offsets.

    Tap t is centred ``c_t`` samples from the sample (−18 … 18, 15 taps) and weighs sample
    ``k`` by a triangle rising from the previous tap's centre and falling to the next one's.
    """
    centres = np.concatenate([-OFFSETS[:0:-1], OFFSETS])  # -18..18, 15 taps
    lo = np.concatenate([[centres[0] - (centres[1] - centres[0])], centres[:-1]])
    hi = np.concatenate([centres[1:], [centres[-1] + (centres[-1] - centres[-2])]])
    kernels = []
    for c, a, b in zip(centres, lo, hi, strict=True):
        d = np.arange(a - c, b - c + 1, dtype=np.float64)  # offsets from the tap's centre
        rise = np.clip(1 + d / max(c - a, 1), 0, 1) * (d <= 0)
        fall = np.clip(1 - d / max(b - c, 1), 0, 1) * (d > 0)
        kernels.append((int(a), rise + fall))
    return kernels


TAP_KERNELS = _tap_kernels()


def _tap_matrix() -> tuple[int, np.ndarray]:
    """The reach ``R`` of the outermost triangle and ``(2R + 1, 15)``: every tap's weights
    over the offsets −R … R, so that all taps are one matrix product."""
    reach = max(max(-first, first + len(kernel) - 1) for first, kernel in TAP_KERNELS)
    matrix = np.zeros((2 * reach + 1, len(TAP_KERNELS)))
    for t, (first, kernel) in enumerate(TAP_KERNELS):
        matrix[reach + first : reach + first + len(kernel), t] = kernel
    return reach, matrix


TAP_REACH, TAP_MATRIX = _tap_matrix()


def tap_filter(values: np.ndarray) -> np.ndarray:
    """``(n, 15)``: per sample, each tap's triangle-weighted average of ``values`` (§3.6.1).

    Samples beyond the stroke's ends do not exist: each average is normalised by the
    weights of the samples that do (a tap wholly beyond an end is 0).
    """
    n, reach = len(values), TAP_REACH
    if n == 0:
        return np.zeros((0, len(TAP_KERNELS)))
    pad = np.zeros((2, n + 2 * reach))
    pad[0, reach : reach + n], pad[1, reach : reach + n] = values, 1.0
    # windows[c, i, j] = pad[c, i + j]: values (and ones) at offsets −R … R from sample i.
    windows = np.lib.stride_tricks.sliding_window_view(pad, 2 * reach + 1, axis=1)
    weighted, total = windows @ TAP_MATRIX
    return np.where(total > 0, weighted / np.maximum(total, 1e-12), 0.0)


def matching_features(samples: np.ndarray, left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """``(n, 32)`` float64: 15 filtered turning angles, 15 filtered thicknesses, 2 end features."""
    theta = tap_filter(turning_angles(samples))
    lam = tap_filter(thickness(samples, left, right))
    return np.concatenate([theta, lam, END_WEIGHT * end_features(samples)], axis=1)


def end_features(samples: np.ndarray) -> np.ndarray:
    """``(n, 2)``: ``x⁻ = min(1, sqrt(d / d_h))`` and ``x⁺`` likewise to the end (§2.5.1).

    ``d`` is the arc length to the start (end), ``d_h`` the history (future) window's
    length: the outermost tap's offset times the median sample spacing.
    """
    step = np.linalg.norm(np.diff(samples, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(step)])
    window = OFFSETS[-1] * (np.median(step) if len(step) else 1.0)
    return np.stack(
        [np.minimum(1, np.sqrt(s / window)), np.minimum(1, np.sqrt((s[-1] - s) / window))], axis=1
    )
