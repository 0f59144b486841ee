"""Planar geometry shared by the simulator, the decoder, the stages and the runtime (numpy only)."""

from __future__ import annotations

import numpy as np


def apply_homography(H: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 3×3 homography to ``(N, 2)`` points.

    Examples
    --------
    >>> apply_homography(np.diag([2.0, 3.0, 1.0]), np.array([[1.0, 1.0]])).tolist()
    [[2.0, 3.0]]
    """
    points = np.asarray(points, dtype=np.float64)
    p = np.column_stack([points, np.ones(len(points))]) @ np.asarray(H, dtype=np.float64).T
    return p[:, :2] / p[:, 2:]


def arc_length(points: np.ndarray) -> np.ndarray:
    """Cumulative arc length along a polyline, starting at 0."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])


def unit_tangents(points: np.ndarray) -> np.ndarray:
    """``(n, 2)`` unit tangents of a polyline: central differences, one-sided at the ends."""
    t = np.gradient(points, axis=0)
    return t / np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-12)


def resample_polyline(points: np.ndarray, n: int) -> np.ndarray:
    """``n`` points evenly spaced in arc length along a polyline."""
    s = arc_length(points)
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, points[:, k]) for k in range(2)], axis=1)
