"""Shared binary morphology against scipy's reference."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from pipeline.morphology import fill_holes


def test_fill_holes_is_scipys_binary_fill_holes():
    """Random masks, rings, masks touching the edge and empty or full ones: the same pixels."""
    rng = np.random.default_rng(3)
    masks = [np.zeros((5, 7), bool), np.ones((4, 4), bool), np.zeros((0, 3), bool)]
    ring = np.zeros((40, 40), bool)
    ring[10:30, 10:30] = True
    ring[14:26, 14:26] = False
    ring[19, 10:14] = False  # a notch that does not reach the hole: still a hole
    masks.append(ring)
    for _ in range(200):
        h, w = rng.integers(1, 50, 2)
        masks.append(ndimage.binary_opening(rng.random((h, w)) < rng.uniform(0.3, 0.8)))
    filled = 0
    for mask in masks:
        expected = ndimage.binary_fill_holes(mask)
        assert np.array_equal(fill_holes(mask), expected)
        filled += int((expected & ~mask).any())
    assert filled > 20  # holes were there to fill
