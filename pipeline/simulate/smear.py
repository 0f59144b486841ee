"""Smear pairs for the capture simulator (dissertation §3.5.2, §3.7).

Per cell of the ``pairs`` sheet: a background stroke B (blue) is painted first; a
foreground stroke F (red) crosses it at 20–90° with another thickness and, where it passes
over B, picks up background paint and drags it along its direction. The share of
background paint in F's paint (the *smearing operator* of §3.5.2) grows through the
overlap Ω and decays exponentially behind it (the trailing region Ψ); over wet paint the
pickup is large, over dry paint small. Paint mixes subtractively:
``R = R_f^(1 − β) · R_b^β`` per wavelength. The truth beside the capture holds F's and B's
masks, the true share β per pixel of F, both spines and the brush direction.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from pipeline.capture.sheet import Rect, mm_to_px
from pipeline.colorimetry.spectra import reflectances_colorchecker
from pipeline.simulate.media import spine_coordinates
from pipeline.simulate.strokes import SPINE_STEP_MM, StrokeGeometry, pressure_profile

PAINTS = {"red": 14, "blue": 12, "orange": 6, "cyan": 17, "green": 13, "magenta": 16}
"""Paint colours by name → ColorChecker patch index (0-based): opaque, distinct hues."""
SHARE_LEVELS = np.linspace(0.0, 1.0, 21)
EDGE_MM = 0.08
"""Half the width of a stroke's antialiased edge."""


def _footprint(
    stroke: StrokeGeometry, points_mm: np.ndarray, edge_mm: float = EDGE_MM
) -> tuple[np.ndarray, ...]:
    """Coverage, arc length (mm) and v of points against a stroke (opaque, edge ramping
    from 0 to 1 over ``edge_mm``)."""
    reach = 0.5 * stroke.width_mm + max(1.0, edge_mm + 0.5)
    dist, idx, side = spine_coordinates(stroke.spine_mm, points_mm, reach)
    half = stroke.half_width_mm[idx]
    cover = np.clip((half - dist) / (2 * edge_mm) + 0.5, 0.0, 1.0)
    return cover, idx * SPINE_STEP_MM, np.clip(side * dist / np.maximum(half, 1e-6), -1.5, 1.5)


@dataclass(frozen=True)
class SmearPair:
    """One simulated smear: B, then F over it, and how F drags B's paint (truth)."""

    cell: int
    cell_rect: Rect
    background: StrokeGeometry
    foreground: StrokeGeometry
    pickup: float
    trail_mm: float
    wet: bool
    angle_deg: float
    fg_paint: str
    bg_paint: str
    span_mm: tuple[float, float] = field(default=(0.0, 0.0))
    """Arc length along F where its spine enters and leaves B."""

    def fields(self, points_mm: np.ndarray) -> dict[str, np.ndarray]:
        """Coverage of B and F and the share β of background paint in F, at points (mm)."""
        c_b, _, _ = _footprint(self.background, points_mm)
        c_f, s, v = _footprint(self.foreground, points_mm)
        s_in, s_out = self.span_mm
        through = np.clip((s - s_in) / max(s_out - s_in, 1e-6), 0.0, 1.0)
        inside = self.pickup * c_b * (0.5 + 0.5 * through)
        behind = (
            self.pickup * np.exp(-np.maximum(s - s_out, 0.0) / self.trail_mm) * (1 - 0.3 * v * v)
        )
        share = np.where(s < s_in, 0.0, np.where(s <= s_out, inside, behind))
        return {"background": c_b, "foreground": c_f, "share": np.clip(share, 0.0, 1.0)}


def strokes_rect(cell: Rect, strokes: tuple[StrokeGeometry, ...], extra_mm: float = 0.0) -> Rect:
    """The part of a cell the strokes can touch (their spines ± half width + 1 mm)."""
    lo = np.min([g.spine_mm.min(axis=0) - g.width_mm / 2 for g in strokes], axis=0) - 1 - extra_mm
    hi = np.max([g.spine_mm.max(axis=0) + g.width_mm / 2 for g in strokes], axis=0) + 1 + extra_mm
    x0, y0, x1, y1 = cell
    return (max(x0, lo[0]), max(y0, lo[1]), min(x1, hi[0]), min(y1, hi[1]))


def _pixel_points(window: tuple[slice, slice], px_per_mm: float) -> np.ndarray:
    rows, cols = window
    ys = (np.arange(rows.start, rows.stop) + 0.5) / px_per_mm
    xs = (np.arange(cols.start, cols.stop) + 0.5) / px_per_mm
    gx, gy = np.meshgrid(xs, ys)
    return np.stack([gx.ravel(), gy.ravel()], axis=1)


@dataclass(frozen=True)
class PairLayer:
    """B or F of a pair as a :class:`pipeline.simulate.scene.PaintedPatch`."""

    pair: SmearPair
    which: str  # "background" | "foreground"
    scales: np.ndarray = field(repr=False)
    spectra: np.ndarray = field(repr=False)

    @property
    def rect_mm(self) -> Rect:
        return strokes_rect(self.pair.cell_rect, (self.pair.background, self.pair.foreground))

    def fields(
        self, window: tuple[slice, slice], cover: np.ndarray, px_per_mm: float
    ) -> tuple[np.ndarray, np.ndarray]:
        f = self.pair.fields(_pixel_points(window, px_per_mm))
        shape = cover.shape
        coverage = f[self.which].reshape(shape) * (cover > 0)
        level = f["share"].reshape(shape) if self.which == "foreground" else np.zeros(shape)
        return level, coverage


def _background_stroke(rng: np.random.Generator, cell: Rect) -> StrokeGeometry:
    """A gently bent stroke through the middle of the cell, any direction (what F crosses)."""
    x0, y0, x1, y1 = cell
    centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2]) + rng.uniform(-3.0, 3.0, 2)
    phi = rng.uniform(0.0, np.pi)
    direction = np.array([np.cos(phi), np.sin(phi)])
    normal = np.array([-direction[1], direction[0]])
    width = float(rng.uniform(5.0, 9.0))
    half_length = 0.5 * min(x1 - x0, y1 - y0) - width - 2.0
    t = np.arange(-half_length, half_length + SPINE_STEP_MM / 2, SPINE_STEP_MM)
    bend = rng.uniform(-3.0, 3.0) * (1.0 - (t / half_length) ** 2)
    spine = centre + t[:, None] * direction + bend[:, None] * normal
    return StrokeGeometry(spine, 0.8 + 0.2 * pressure_profile(rng, len(t)), width)


def _crossing(rng: np.random.Generator, cell: Rect, background: StrokeGeometry, width: float):
    """A foreground spine crossing B at 20–90° near B's middle, kept inside the cell.

    F starts well before B (its round start clear of B) and runs on well past it (room for
    the trail); crossings the cell has no room for are drawn again.
    """
    spine = background.spine_mm
    x0, y0, x1, y1 = cell
    margin = 2.0 + width
    need_before = 0.5 * background.width_mm + width + 3.0
    need_after = 0.5 * background.width_mm + 2.0 * width + 5.0
    for _ in range(50):
        k = int(rng.uniform(0.4, 0.6) * (len(spine) - 1))
        tangent = spine[min(k + 5, len(spine) - 1)] - spine[max(k - 5, 0)]
        tangent /= np.linalg.norm(tangent)
        angle = np.deg2rad(rng.uniform(20.0, 90.0)) * rng.choice([-1.0, 1.0])
        c, s = np.cos(angle), np.sin(angle)
        direction = np.array([c * tangent[0] - s * tangent[1], s * tangent[0] + c * tangent[1]])
        if rng.random() < 0.5:
            direction = -direction

        def room(sign: float, most: float, direction=direction, k=k) -> float:
            t = most
            while t > 0.0:
                end = spine[k] + sign * t * direction
                if x0 + margin <= end[0] <= x1 - margin and y0 + margin <= end[1] <= y1 - margin:
                    return t
                t -= 0.5
            return 0.0

        # The stroke crosses B over |half width / sin(angle)| along F.
        across = 0.5 * background.width_mm / max(abs(s), 0.2)
        before, after = room(-1.0, 18.0 + across), room(1.0, 26.0 + across)
        if before >= need_before + across and after >= need_after + across:
            break
    t = np.arange(-before, after + SPINE_STEP_MM / 2, SPINE_STEP_MM)
    bend = rng.uniform(-0.02, 0.02) * (t - t.mean()) ** 2
    normal = np.array([-direction[1], direction[0]])
    fg_spine = (
        spine[k] + t[:, None] * direction + (bend - bend[np.argmin(np.abs(t))])[:, None] * normal
    )
    return fg_spine, abs(float(np.rad2deg(angle)))


def smear_pairs(
    cells: tuple[Rect, ...],
    rng: np.random.Generator,
    fg_paint: str = "red",
    bg_paint: str = "blue",
) -> list[SmearPair]:
    """One smear pair per cell: B at random, F crossing it; wet and dry alternate."""
    pairs = []
    for k, cell in enumerate(cells):
        background = _background_stroke(rng, cell)
        width = float(np.clip(background.width_mm * rng.uniform(0.6, 1.5), 4.0, 10.0))
        spine, angle = _crossing(rng, cell, background, width)
        foreground = StrokeGeometry(spine, 0.85 + 0.15 * pressure_profile(rng, len(spine)), width)
        wet = k % 2 == 0
        pickup = rng.uniform(0.35, 0.6) if wet else rng.uniform(0.06, 0.14)
        pair = SmearPair(
            k + 1, cell, background, foreground, float(pickup), float(rng.uniform(4.0, 10.0)),
            wet, angle, fg_paint, bg_paint,
        )  # fmt: skip
        on_b, _, _ = _footprint(background, spine)
        inside = np.nonzero(on_b >= 0.5)[0]
        span = (inside[0] * SPINE_STEP_MM, inside[-1] * SPINE_STEP_MM) if len(inside) else (0, 0)
        pairs.append(replace(pair, span_mm=(float(span[0]), float(span[1]))))
    return pairs


def pair_layers(pairs: list[SmearPair]) -> list[PairLayer]:
    """Every pair's B then F as painted patches, in painting order (all B first)."""
    cc = reflectances_colorchecker()
    layers = []
    for which in ("background", "foreground"):
        for pair in pairs:
            fg, bg = cc[PAINTS[pair.fg_paint]], cc[PAINTS[pair.bg_paint]]
            if which == "background":
                layers.append(PairLayer(pair, which, np.array([0.0, 1.0]), np.stack([bg, bg])))
            else:
                mixes = fg[None] ** (1 - SHARE_LEVELS[:, None]) * bg[None] ** SHARE_LEVELS[:, None]
                layers.append(PairLayer(pair, which, SHARE_LEVELS, mixes))
    return layers


def pair_truth(pair: SmearPair, truth_dir: Path, stem: str, px_per_mm: float, write_png) -> dict:
    """Write a pair's true masks and share map (cell px); return its truth record."""
    x0, y0, x1, y1 = pair.cell_rect
    window = (
        slice(round(y0 * px_per_mm), round(y1 * px_per_mm)),
        slice(round(x0 * px_per_mm), round(x1 * px_per_mm)),
    )
    shape = (window[0].stop - window[0].start, window[1].stop - window[1].start)
    f = pair.fields(_pixel_points(window, px_per_mm))
    names = {}
    for key, values in (
        ("background", f["background"] >= 0.5),
        ("foreground", f["foreground"] >= 0.5),
        ("share", f["share"] * (f["foreground"] >= 0.5)),
    ):
        names[key] = f"{stem}.truth/pair{pair.cell:02d}.{key}.png"
        write_png(truth_dir / f"pair{pair.cell:02d}.{key}.png", values.reshape(shape).astype(float))
    return {
        "cell": pair.cell,
        "cell_rect_mm": list(pair.cell_rect),
        "origin_px": [window[1].start, window[0].start],
        "masks": names,
        "foreground_spine_rect_px": np.round(
            mm_to_px(pair.foreground.spine_mm[::10], px_per_mm), 4
        ).tolist(),
        "background_spine_rect_px": np.round(
            mm_to_px(pair.background.spine_mm[::10], px_per_mm), 4
        ).tolist(),
        "foreground_width_mm": round(pair.foreground.width_mm, 6),
        "background_width_mm": round(pair.background.width_mm, 6),
        "pickup": round(pair.pickup, 6),
        "trail_mm": round(pair.trail_mm, 6),
        "wet": pair.wet,
        "angle_deg": round(pair.angle_deg, 4),
        "fg_paint": pair.fg_paint,
        "bg_paint": pair.bg_paint,
        "overlap_span_mm": [round(v, 4) for v in pair.span_mm],
    }
