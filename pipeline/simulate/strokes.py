"""Known stroke geometry for the simulator: spines, pressure profiles and widths.

A stroke is a smooth curve inside a sheet cell with a pressure profile along it; the
simulator sweeps a medium along it (:mod:`pipeline.simulate.media`) and records the spine as
ground truth (dissertation §3.5.1: exemplars vary in curvature, pressure and thickness).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.capture.sheet import Rect

SPINE_STEP_MM = 0.1
"""Sampling step of the dense true spine."""


@dataclass(frozen=True)
class StrokeGeometry:
    """A stroke's truth: dense spine (mm), pressure in [0, 1] per spine point, full width (mm)."""

    spine_mm: np.ndarray
    pressure: np.ndarray
    width_mm: float

    @property
    def half_width_mm(self) -> np.ndarray:
        """Half width at each spine point: pressure scales the width (§3.5.1)."""
        return 0.5 * self.width_mm * self.pressure

    def resampled(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """``n`` spine points and pressures evenly spaced in arc length."""
        seg = np.linalg.norm(np.diff(self.spine_mm, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        t = np.linspace(0.0, s[-1], n)
        pts = np.stack([np.interp(t, s, self.spine_mm[:, k]) for k in range(2)], axis=1)
        return pts, np.interp(t, s, self.pressure)


def _bezier(control: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Cubic Bézier curve through four control points at parameters ``t``."""
    t = t[:, None]
    return (
        (1 - t) ** 3 * control[0]
        + 3 * (1 - t) ** 2 * t * control[1]
        + 3 * (1 - t) * t**2 * control[2]
        + t**3 * control[3]
    )


def _arc_resample(curve: np.ndarray, step: float) -> np.ndarray:
    """Resample a polyline to a constant arc-length step."""
    seg = np.linalg.norm(np.diff(curve, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.arange(0.0, s[-1], step)
    return np.stack([np.interp(t, s, curve[:, k]) for k in range(2)], axis=1)


def pressure_profile(rng: np.random.Generator, n: int) -> np.ndarray:
    """A pressure profile: quick rise, a wandering middle, a taper at the lift-off."""
    t = np.linspace(0.0, 1.0, n)
    rise = 1.0 - np.exp(-t / rng.uniform(0.03, 0.10))
    fall = 1.0 - np.exp(-(1.0 - t) / rng.uniform(0.05, 0.25))
    wander = 1.0 + rng.uniform(0.05, 0.25) * np.sin(
        2 * np.pi * (rng.uniform(0.5, 1.5) * t + rng.uniform())
    )
    p = rise * fall * wander
    return np.clip(0.35 + 0.65 * p / p.max(), 0.0, 1.0)


def random_stroke(
    rng: np.random.Generator, cell: Rect, width_range_mm: tuple[float, float]
) -> StrokeGeometry:
    """A random stroke that stays inside ``cell`` with a safety margin.

    Curvature comes from Bézier control points pushed off the chord (from nearly straight
    to a strong bend); the direction, length, width and pressure vary per stroke.
    """
    x0, y0, x1, y1 = cell
    width = rng.uniform(*width_range_mm)
    margin = 0.5 * width + 3.0
    centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
    half = np.array([(x1 - x0) / 2 - margin, (y1 - y0) / 2 - margin])
    angle = rng.uniform(0, np.pi)
    direction = np.array([np.cos(angle), np.sin(angle)])
    normal = np.array([-direction[1], direction[0]])
    length = rng.uniform(1.6, 2.6) * half.min()
    bend = rng.uniform(-0.6, 0.6) * length
    twist = rng.uniform(-0.3, 0.3) * length
    control = np.array(
        [
            -0.5 * length * direction,
            -0.2 * length * direction + (bend + twist) * normal,
            0.2 * length * direction + (bend - twist) * normal,
            0.5 * length * direction,
        ]
    )
    curve = _bezier(control, np.linspace(0, 1, 400))
    curve -= 0.5 * (curve.min(axis=0) + curve.max(axis=0))
    extent = 0.5 * (curve.max(axis=0) - curve.min(axis=0))
    curve *= min(1.0, float(np.min(half / np.maximum(extent, 1e-9))))
    spine = _arc_resample(curve + centre, SPINE_STEP_MM)
    return StrokeGeometry(
        spine_mm=spine, pressure=pressure_profile(rng, len(spine)), width_mm=float(width)
    )
