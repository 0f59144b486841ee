"""The texture statistics of ``eval runtime``'s stroke rows, on images of known form."""

from __future__ import annotations

import numpy as np

from pipeline.evaluation.runtime_eval import texture


def _streaks(angle: float, size: int = 160) -> tuple[np.ndarray, np.ndarray]:
    """Lightness of fine streaks along ``angle`` (radians; sums of plane waves, long along
    and down to 2.2 px across, so rotating the streaks is exact; standard deviation about
    3.5 L*) and the stroke's tangent."""
    rng = np.random.default_rng(3)
    n = 1500
    along, across = rng.normal(0, 0.04, n), rng.uniform(-0.45, 0.45, n)
    amplitude, phase = rng.uniform(0.2, 1.0, n), rng.uniform(0, 2 * np.pi, n)
    t = np.array([np.cos(angle), np.sin(angle)])
    kx, ky = along * t[0] - across * t[1], along * t[1] + across * t[0]
    y, x = np.mgrid[0:size, 0:size].astype(float)
    L = 50.0 + 0.2 * sum(
        a * np.cos(2 * np.pi * (u * x + w * y) + p)
        for a, u, w, p in zip(amplitude, kx, ky, phase, strict=True)
    )
    return L, np.broadcast_to(t, (size, size, 2))


def test_anisotropy_does_not_depend_on_how_the_streaks_lie_on_the_grid():
    """Exemplars lie on their sheets at any angle and the queries run along any direction:
    the same streaks at 0°, 22.5° and 45° must read the same along/across energy (central
    differences read 0.093, 0.119 and 0.019 here)."""
    readings = []
    for degrees in (0.0, 22.5, 45.0):
        L, tangent = _streaks(np.radians(degrees))
        coverage = np.zeros_like(L)
        coverage[10:-10, 10:-10] = 1.0
        s = np.where(coverage > 0, 0.5, np.nan)
        readings.append(texture(L, coverage, s, tangent).anisotropy)
    print(f"\nalong/across energy at 0°, 22.5°, 45°: {np.round(readings, 4)}")
    assert max(readings) / min(readings) < 1.15


def test_interior_anisotropy_leaves_the_outline_out():
    """The same streaks inside a band of constant width and inside one widening along the
    stroke (both running off the image: no ends): the widening outline adds along-stroke
    energy at the rim, the interior reads the streaks alike."""
    L, tangent = _streaks(0.0)
    x = np.arange(L.shape[1], dtype=float)
    rows = np.arange(L.shape[0], dtype=float)[:, None] - 80.0
    readings = {}
    for name, half in (("parallel", 30.0 + 0 * x), ("widening", 10.0 + 0.3 * x)):
        coverage = np.clip(half[None, :] - np.abs(rows) + 0.5, 0.0, 1.0)
        painted = 100.0 - coverage * (100.0 - L)
        s = np.where(coverage > 0, 0.5, np.nan)
        readings[name] = texture(painted, coverage, s, tangent)
    whole = {k: round(t.anisotropy, 4) for k, t in readings.items()}
    inner = {k: round(t.interior_anisotropy, 4) for k, t in readings.items()}
    print(f"\nwhole {whole}, interior {inner}")
    assert whole["widening"] > 1.5 * whole["parallel"]
    assert abs(np.log(inner["widening"] / inner["parallel"])) < 0.1
