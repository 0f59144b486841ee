"""Pen-stroke features for HelpingHand's piecewise matching (dissertation §2.5.1).

Part of the pen library format: the pen stage stores them per library sample and the
runtime computes the same for a query, so both import them from here (numpy only).

Both designs of §2.5.1, each ending with the end features ``x⁻, x⁺``
(:func:`pipeline.library.features.end_features`) and weighting the shape part by ``W``:

- **filtered velocities**: ``v_i = x_i − x_{i−1}`` (``v_0 = 0``) in units of the sample
  spacing, triangle-filtered into 15 taps per axis (7 history, the sample, 7 future; the
  taps of §3.6.1, widths growing with distance) → 2 × 15 + 2 = 32 values, ``W = 0.3``;
- **shape contexts**: log-polar histograms (6 angles × 5 radii) of the 30 samples before
  and, separately, the 30 after (so left-to-right and right-to-left differ) → 62 values.

Velocities are not rotated into a local frame: strokes drawn up and down, left and right,
differ in pose (§2.3.3, gravity and directionality), and so must their features.
"""

from __future__ import annotations

import numpy as np

from pipeline.geometry import arc_length
from pipeline.library.features import end_features, tap_filter

VELOCITY_WEIGHT = 0.3
SHAPE_CONTEXT_WEIGHT = 1.0
CONTEXT_SAMPLES = 30
ANGULAR_BINS = 6
RADIAL_BINS = 5
FEATURES = ("velocity", "shape_context")
N_FEATURES = {"velocity": 2 * 15 + 2, "shape_context": 2 * ANGULAR_BINS * RADIAL_BINS + 2}


def resample(points: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Points uniformly spaced in arc length (§2.3), and where each lies on the input.

    Returns
    -------
    positions
        ``(m, 2)``, ``m = round(length / spacing) + 1`` (at least 2), first and last at the
        input's ends.
    at
        ``(m,)`` arc length of each along the input: interpolate any per-point attribute
        (pose) with ``np.interp(at, arc_length(points), values)``.
    """
    s = arc_length(points)
    m = max(round(s[-1] / spacing) + 1, 2)
    at = np.linspace(0.0, s[-1], m)
    keep = np.concatenate([[True], np.diff(s) > 0])  # repeated points would stall interp
    positions = np.stack([np.interp(at, s[keep], points[keep, c]) for c in range(2)], axis=1)
    return positions, at


def velocity_features(positions: np.ndarray, spacing: float) -> np.ndarray:
    """``(m, 32)`` filtered velocities and end features of a resampled stroke."""
    v = np.vstack([np.zeros((1, 2)), np.diff(positions, axis=0)]) / spacing
    taps = np.concatenate([tap_filter(v[:, 0]), tap_filter(v[:, 1])], axis=1)
    return np.concatenate([end_features(positions), VELOCITY_WEIGHT * taps], axis=1)


def shape_context_features(positions: np.ndarray, spacing: float) -> np.ndarray:
    """``(m, 62)`` split shape contexts and end features of a resampled stroke.

    Radii are binned logarithmically from one spacing to ``CONTEXT_SAMPLES`` spacings;
    each histogram is divided by ``CONTEXT_SAMPLES`` (a stroke's start has an empty past).
    """
    m = len(positions)
    edges = np.geomspace(spacing, CONTEXT_SAMPLES * spacing * 1.0001, RADIAL_BINS + 1)
    out = np.zeros((m, 2, ANGULAR_BINS * RADIAL_BINS))
    offsets = np.arange(1, CONTEXT_SAMPLES + 1)
    for side, sign in enumerate((-1, 1)):
        j = np.arange(m)[:, None] + sign * offsets[None, :]  # (m, C)
        valid = (j >= 0) & (j < m)
        d = positions[np.clip(j, 0, m - 1)] - positions[:, None, :]
        r = np.linalg.norm(d, axis=2)
        angle = np.mod(np.arctan2(d[..., 1], d[..., 0]), 2 * np.pi)
        a_bin = np.minimum((angle / (2 * np.pi) * ANGULAR_BINS).astype(int), ANGULAR_BINS - 1)
        r_bin = np.clip(np.searchsorted(edges, r) - 1, 0, RADIAL_BINS - 1)
        bins = a_bin * RADIAL_BINS + r_bin
        rows = np.broadcast_to(np.arange(m)[:, None], bins.shape)
        np.add.at(out[:, side], (rows[valid], bins[valid]), 1.0 / CONTEXT_SAMPLES)
    return np.concatenate([end_features(positions), SHAPE_CONTEXT_WEIGHT * out.reshape(m, -1)], 1)


def pen_features(positions: np.ndarray, spacing: float, design: str) -> np.ndarray:
    """The features of one resampled stroke by design name (:data:`FEATURES`)."""
    if design == "velocity":
        return velocity_features(positions, spacing)
    if design == "shape_context":
        return shape_context_features(positions, spacing)
    raise ValueError(f"feature design must be one of {', '.join(FEATURES)}, not {design!r}")
