"""Smudge pairs for the capture simulator (dissertation §3.5.2, §3.7.6).

Per cell of the ``pairs`` sheet a background stroke of one paint is laid down; a clean
tool (a finger) then smudges across it, moving pigment along its direction: inside the
tool's footprint the pigment density becomes ``D1 = (1 − m) D0 + m Σ_k w_k D0(x − t_k d)``.
A share ``m`` of the pigment is picked up and set down progressively further along ``d``:
the carried paint thins out exponentially over ``δ`` (weights ``w_k ∝ exp(−t_k / δ)``),
and the finger is clean before it touched down (no source behind the path's start). ``m``
follows the finger's pressure: full on its centre line, a fifth at its soft-edged sides,
ramping in and out over its first and last millimetres, and uneven across the finger (its
ridges and the paint's grip: ``ridges``, fixed across the footprint for the whole pass),
so a smudge lifts and lays its paint in streaks along the motion; the finger's contact
narrows as it lifts off (``LIFT_SHARE``), so the wipe tapers towards its fading tail. The sheet
is photographed *before* and *after* the smudge, the camera moved in between (another
pose and exposure). The truth holds the density before and after and the moved pigment
``D1 − D0`` per pixel (cell px at the truth resolution), and each pair's ridge waves and
contact at touch-down and lift-off.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pipeline.capture.sheet import Rect
from pipeline.colorimetry.spectra import reflectances_colorchecker
from pipeline.simulate.smear import (
    PAINTS,
    _background_stroke,
    _footprint,
    _pixel_points,
    strokes_rect,
)
from pipeline.simulate.strokes import SPINE_STEP_MM, StrokeGeometry

DENSITY_LEVELS = np.linspace(0.0, 1.0, 21)
CARRY_SAMPLES = 12
"""Quadrature points of the carried paint's exponential tail (over 0 … 3 δ)."""
TOUCH_MM = 2.0
"""Length over which the finger's pressure ramps up after touch-down and down before lift-off."""
FINGER_EDGE_MM = 0.6
"""The finger's footprint fades out over twice this at its sides."""
LIFT_SHARE, LIFT_CONTACT = 0.55, 0.55
"""The finger's contact narrows over the last ``LIFT_SHARE`` of its path to ``LIFT_CONTACT``
of its width as it lifts off."""
RIDGE_WAVES = 5
"""Sinusoids across the finger whose sum is its uneven pressure (``SmudgePair.ridges``)."""
RIDGE_CYCLES = (1.0, 4.0)
"""Their frequencies, cycles per unit of v (streaks 0.75–5 mm apart on a 6–10 mm finger)."""
RIDGE_AMPLITUDE = 0.25
"""Each wave's amplitude, relative to the finger's mean pressure."""


@dataclass(frozen=True)
class SmudgePair:
    """A background stroke and the smudge across it."""

    cell: int
    cell_rect: Rect
    background: StrokeGeometry
    tool: StrokeGeometry
    strength: float
    drag_mm: float
    paint: str
    ridge_waves: tuple[tuple[float, float, float], ...] = ()
    """Frequency (cycles per unit v), phase and amplitude of each wave of :meth:`ridges`."""

    def ridges(self, v: np.ndarray) -> np.ndarray:
        """The finger's relative pressure across its footprint (mean 1, at least 0.15)."""
        f, phase, a = np.asarray(self.ridge_waves, dtype=float).reshape(-1, 3).T
        waves = a[None] * np.sin(2 * np.pi * f[None] * v[:, None] + phase[None])
        return np.clip(1.0 + waves.sum(axis=1), 0.15, 1.8)

    def density(self, points_mm: np.ndarray, after: bool) -> np.ndarray:
        """Pigment density (0 paper … 1 the full stroke) at points, before or after."""
        d0, _, _ = _footprint(self.background, points_mm)
        if not after:
            return d0
        tool, s, v = _footprint(self.tool, points_mm, FINGER_EDGE_MM)
        under = np.nonzero(tool > 0)[0]  # only the finger's footprint changes
        s, v = s[under], v[under]
        spine = self.tool.spine_mm
        length = (len(spine) - 1) * SPINE_STEP_MM
        k = np.clip(np.round(s / SPINE_STEP_MM).astype(int), 0, len(spine) - 1)
        direction = np.gradient(spine, axis=0)[k]
        direction /= np.maximum(np.linalg.norm(direction, axis=1, keepdims=True), 1e-9)
        t = (np.arange(CARRY_SAMPLES) + 0.5) * 3.0 * self.drag_mm / CARRY_SAMPLES
        w = np.exp(-t / self.drag_mm)
        w /= w.sum()
        carried = np.zeros(len(under))
        for t_k, w_k in zip(t, w, strict=True):
            # Each sample stands for a slice 3 δ / K long: its edge is that soft, so the
            # sum ramps smoothly instead of showing K shifted copies of the stroke's edge.
            source, _, _ = _footprint(self.background, points_mm[under] - t_k * direction, t[0])
            carried += w_k * source * (s >= t_k)
        ramp = np.clip(np.minimum(s, length - s) / TOUCH_MM, 0.0, 1.0)
        pressure = (1.0 - 0.8 * np.clip(v, -1.0, 1.0) ** 2) * (3 - 2 * ramp) * ramp * ramp
        m = self.strength * tool[under] * pressure * self.ridges(v)
        after = d0.copy()
        after[under] = (1.0 - m) * d0[under] + m * carried
        return after


@dataclass(frozen=True)
class DensityLayer:
    """A pair's paint at its density (a :class:`pipeline.simulate.scene.PaintedPatch`)."""

    pair: SmudgePair
    after: bool
    paper: np.ndarray = field(repr=False)
    scales: np.ndarray = field(default_factory=lambda: DENSITY_LEVELS, repr=False)

    @property
    def rect_mm(self) -> Rect:
        pair = self.pair
        return strokes_rect(pair.cell_rect, (pair.background, pair.tool), pair.drag_mm)

    @property
    def spectra(self) -> np.ndarray:
        paint = reflectances_colorchecker()[PAINTS[self.pair.paint]]
        t = DENSITY_LEVELS[:, None]
        return self.paper[None] ** (1 - t) * paint[None] ** t

    def fields(
        self, window: tuple[slice, slice], cover: np.ndarray, px_per_mm: float
    ) -> tuple[np.ndarray, np.ndarray]:
        density = self.pair.density(_pixel_points(window, px_per_mm), self.after).reshape(
            cover.shape
        )
        # Where there is no pigment the paper (and its texture) shows untouched.
        return density, np.clip(density * 50.0, 0.0, 1.0) * (cover > 0)


def smudge_pairs(cells: tuple[Rect, ...], rng: np.random.Generator, paint: str = "blue"):
    """One smudge per cell: a background stroke and a tool path across its middle."""
    pairs = []
    for k, cell in enumerate(cells):
        background = _background_stroke(rng, cell)
        spine = background.spine_mm
        mid = spine[len(spine) // 2]
        tangent = spine[len(spine) // 2 + 5] - spine[len(spine) // 2 - 5]
        tangent /= np.linalg.norm(tangent)
        angle = np.deg2rad(rng.uniform(30.0, 90.0)) * rng.choice([-1.0, 1.0])
        c, s = np.cos(angle), np.sin(angle)
        d = np.array([c * tangent[0] - s * tangent[1], s * tangent[0] + c * tangent[1]])
        t = np.arange(-10.0, 10.0 + SPINE_STEP_MM / 2, SPINE_STEP_MM)
        lifting = np.clip((t - t[0]) / (t[-1] - t[0]) - 1.0 + LIFT_SHARE, 0.0, None) / LIFT_SHARE
        contact = 1.0 - (1.0 - LIFT_CONTACT) * (3 - 2 * lifting) * lifting * lifting
        tool = StrokeGeometry(mid + t[:, None] * d, contact, float(rng.uniform(6.0, 10.0)))
        strength, drag = float(rng.uniform(0.4, 0.8)), float(rng.uniform(3.0, 7.0))
        ridge_waves = tuple(
            (float(f), float(phase), RIDGE_AMPLITUDE)
            for f, phase in zip(
                rng.uniform(*RIDGE_CYCLES, RIDGE_WAVES),
                rng.uniform(0.0, 2 * np.pi, RIDGE_WAVES),
                strict=True,
            )
        )
        pairs.append(SmudgePair(k + 1, cell, background, tool, strength, drag, paint, ridge_waves))
    return pairs


def pair_truth(pair: SmudgePair, truth_dir, stem: str, px_per_mm: float, write_png) -> dict:
    """Write a pair's true densities and moved pigment (cell px); return its record."""
    x0, y0, x1, y1 = pair.cell_rect
    window = (
        slice(round(y0 * px_per_mm), round(y1 * px_per_mm)),
        slice(round(x0 * px_per_mm), round(x1 * px_per_mm)),
    )
    shape = (window[0].stop - window[0].start, window[1].stop - window[1].start)
    points = _pixel_points(window, px_per_mm)
    before = pair.density(points, False).reshape(shape)
    after = pair.density(points, True).reshape(shape)
    names = {}
    for key, values in (("before", before), ("after", after), ("moved", (after - before + 1) / 2)):
        names[key] = f"{stem}.truth/pair{pair.cell:02d}.{key}.png"
        write_png(truth_dir / f"pair{pair.cell:02d}.{key}.png", values)
    return {
        "cell": pair.cell,
        "origin_px": [window[1].start, window[0].start],
        "masks": names,
        "moved_encoding": "png value v: moved = 2 v - 1",
        "strength": round(pair.strength, 6),
        "drag_mm": round(pair.drag_mm, 6),
        "ridge_waves": [[round(x, 6) for x in wave] for wave in pair.ridge_waves],
        "contact": [round(float(c), 6) for c in pair.tool.pressure[[0, -1]]],
        "paint": pair.paint,
    }
