"""Planar projective geometry shared by the simulator, the decoder and the evaluation."""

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
