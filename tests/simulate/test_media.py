"""Capture simulator building blocks against brute force."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.simulate.media import spine_coordinates


@pytest.mark.parametrize("shape", ["wave", "loop", "ring"])
def test_spine_coordinates_are_the_nearest_spine_point(shape):
    """Distance, nearest index and side of every point, as a full distance matrix gives
    them (of equally near spine points the first); points beyond the reach get ``2 reach``
    and index 0."""
    t = np.linspace(0.0, 1.0, 300)
    if shape == "wave":
        spine = np.stack([5 + 30 * t, 10 + 4 * np.sin(7 * t)], axis=1)
    elif shape == "loop":  # coils over itself: the nearest spine point may be another turn's
        spine = np.stack([10 + 3 * np.cos(12 * t) + 6 * t, 10 + 3 * np.sin(12 * t)], axis=1)
    else:  # a closed ring (the chain's): its first and last points are one
        spine = np.stack([10 + 3 * np.cos(2 * np.pi * t), 10 + 3 * np.sin(2 * np.pi * t)], axis=1)
        spine[-1] = spine[0]
    reach = 2.3
    rng = np.random.default_rng(7)
    lo, hi = spine.min(axis=0) - reach - 1, spine.max(axis=0) + reach + 1
    gx, gy = np.meshgrid(np.arange(lo[0], hi[0], 0.1), np.arange(lo[1], hi[1], 0.1))
    points = np.stack([gx.ravel(), gy.ravel()], axis=1) + rng.normal(0, 0.02, (gx.size, 2))

    dist, idx, side = spine_coordinates(spine, points, reach)

    full = np.linalg.norm(points[:, None, :] - spine[None, :, :], axis=2)
    nearest = full.argmin(axis=1)
    truth = full[np.arange(len(points)), nearest]
    inside = truth <= reach
    assert 0.2 < inside.mean() < 0.9  # both kinds of point are tested
    assert np.allclose(dist[inside], truth[inside], rtol=0, atol=1e-12)
    assert np.array_equal(idx[inside], nearest[inside])
    assert np.all(dist[~inside] == 2 * reach) and np.all(idx[~inside] == 0)
    tangent = np.gradient(spine, axis=0)[nearest]
    rel = points - spine[nearest]
    expected_side = np.sign(tangent[:, 0] * rel[:, 1] - tangent[:, 1] * rel[:, 0])
    assert np.array_equal(side[inside], expected_side[inside])
