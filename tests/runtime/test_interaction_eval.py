"""The statistics of ``eval runtime``'s smear and smudge keys, on images of known form."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.evaluation.interaction_eval import exit_step, falloff, share_towards, tv_anisotropy


def _edge_field(profile) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixels at signed distances −8 … 8 px (0.25 px apart) from an edge, 41 across it."""
    d, v = np.meshgrid(np.arange(-8, 8, 0.25), np.linspace(-1, 1, 41), indexing="ij")
    return profile(d), d, v


def test_exit_step_is_the_largest_step_per_px_anywhere_along_the_edge():
    ramp, d, v = _edge_field(lambda d: 0.3 - 0.01 * d)
    assert exit_step(ramp, d, v) == pytest.approx(0.01, abs=1e-9)
    step, d, v = _edge_field(lambda d: np.where(d < 0, 0.3, 0.1))
    assert exit_step(step, d, v) == pytest.approx(0.2, abs=1e-9)
    # A seam over part of the edge's length counts: the largest step anywhere along it.
    part = np.where((d >= 0) & (v > 0.5), 0.1, 0.3 - 0.01 * d)
    assert exit_step(part, d, v) == pytest.approx(0.2, abs=0.01)


def test_falloff_measures_80_to_20_percent_of_the_peak_the_last_time():
    x = np.linspace(0, 1, 4001)
    ramp = np.clip((1.0 - x) / 0.5, 0, 1)  # flat to 0.5, then linear to 0 at 1
    assert falloff(x, ramp, 0.0, 1.0) == pytest.approx(0.3, abs=0.01)
    # A dip at the start (the exemplar's first bin) does not move it.
    dipped = np.where(x < 0.05, 0.0, ramp)
    assert falloff(x, dipped, 0.0, 1.0) == pytest.approx(0.3, abs=0.01)
    # Never falling to 20 %: the distance runs to the end of the range (the peak is the
    # first bin's mean, at x = 0.025).
    x80 = (1 - 0.8 * (1 - 0.5 * 0.025)) / 0.5
    assert falloff(x, 1 - 0.5 * x, 0.0, 1.0) == pytest.approx(1.0 - x80, abs=0.01)


def test_tv_anisotropy_in_stroke_coordinates():
    t, v = np.meshgrid(np.linspace(1, 2, 200), np.linspace(-0.6, 0.6, 200), indexing="ij")
    along = tv_anisotropy(2.0 - t, t, v)  # fades along the motion only
    streaks = tv_anisotropy(0.5 + 0.1 * np.sin(40 * v), t, v)  # streaks along the motion
    assert along > 1e6 and streaks < 1e-6
    both = tv_anisotropy((2.0 - t) * (0.5 + 0.1 * np.sin(40 * v)), t, v)
    assert streaks < both < along


def test_share_towards_projects_between_two_colours():
    start, target = np.array([50.0, 60.0, 40.0]), np.array([30.0, 20.0, -60.0])
    mixed = np.stack([start + s * (target - start) for s in (0.0, 0.25, 1.0)])
    assert np.allclose(share_towards(mixed, start, target), [0.0, 0.25, 1.0])


def test_tv_anisotropy_reads_a_sharp_and_a_blurred_bar_edge_alike():
    """The same streaked deposit, fading along the motion past a bar: the bar's edge sharp
    (a painted scene) or blurred over a few px (a photo, whose pixels of bar paint are left
    out, d0 ≥ 0.05): its rise from the edge is not measured, so both read alike however
    short Ψ is (counting the rise, the sharp edge read 0.68 against the photo's 0.23 on a
    40-px Ψ)."""
    y, x = np.mgrid[0:120, 0:220].astype(float)
    v = (y - 60) / 60
    blurred = 1 / (1 + np.exp((x - 40.5) / 0.8))
    for length in (20.0, 40.0, 160.0):
        t = 1 + (x - 40) / length
        fading = np.clip((x - 40) / 5, 0, 1) * np.exp(-(x - 40) / (length / 2))
        deposit = np.where(x >= 40, fading * (1 + 0.3 * np.sin(2 * np.pi * y / 15)), 0.0)
        readings = []
        for paint, density in ((x < 40, deposit), (blurred >= 0.05, deposit + blurred)):
            core = ~paint & (t > 1) & (np.abs(v) < 0.6)
            readings.append(tv_anisotropy(density[core], t[core], v[core]))
        assert readings[0] == pytest.approx(readings[1], rel=0.05), (length, readings)
