"""Simulated artists drawing with a pen: recordings with pose by construction (§2.3).

Each :class:`PenArtist` has habits of hand and pose, drawn from its seed:

- **trajectory**: letter size, slant, roundness (corner cutting of the Hershey glyphs'
  polylines), a slow personal wobble;
- **pressure**: a base level, ramps at the stroke's start and end (their lengths), a
  heavier hand in one direction of travel, more (or less) pressure in tight turns;
- **tilt**: a resting tilt, swinging with the direction of travel by the artist's gain
  and phase;
- **rotation**: a resting twist, a quadratic positional component over the page (§2.3.2)
  and a direction-dependent swing;
- noise: a smooth (AR(1)) wobble on every attribute, and a small grip offset per stroke.

So an artist's pose is predictable from the trajectory (direction, curvature, distance to
the stroke's ends) and differs between artists (phases and gains). Pages are pangrams in
the Hershey cursive font (``hershey-fonts``, MIT) or line drawings of loops, waves,
spirals and zigzags; the pen is sampled at 140 Hz, slower in turns and near the ends.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import cache

import numpy as np

from pipeline.formats.pen import SCHEMA_VERSION
from pipeline.library.pen_features import resample

RATE_HZ = 140.0
PAGE = (1600.0, 1000.0)
PANGRAMS = (
    "the quick brown fox jumps over the lazy dog",
    "pack my box with five dozen liquor jugs",
    "sphinx of black quartz judge my vow",
    "how vexingly quick daft zebras jump",
)
PAGES = ("pangram", "drawing")


@dataclass(frozen=True)
class PenArtist:
    """One simulated artist's habits (angles in degrees, lengths in px)."""

    name: str
    size: float
    slant: float
    roundness: int
    speed: float
    pressure_base: float
    ramp_in: float
    ramp_out: float
    heavy_direction: float
    direction_gain: float
    curvature_gain: float
    tilt_x: float
    tilt_y: float
    tilt_gain: float
    tilt_phase: float
    twist: float
    twist_position: tuple[float, ...]
    twist_gain: float
    twist_phase: float
    lag: float
    noise: float

    def to_json(self) -> dict:
        return asdict(self)


GOLDEN_ANGLE = 137.508


def pen_artist(name: str, seed: int, number: int = 0) -> PenArtist:
    """An artist whose habits are drawn from ``seed``; the ``number``-th artist's phases
    (which direction presses, tilts and twists the pen) are turned by ``number`` golden
    angles, so any few artists differ clearly."""
    rng = np.random.default_rng(seed)
    turn = GOLDEN_ANGLE * number
    return PenArtist(
        name=name,
        size=float(rng.uniform(55, 75)),
        slant=float(rng.uniform(-0.1, 0.45)),
        roundness=int(rng.integers(1, 4)),
        speed=float(rng.uniform(350, 650)),
        pressure_base=float(rng.uniform(0.45, 0.7)),
        ramp_in=float(rng.uniform(8, 40)),
        ramp_out=float(rng.uniform(10, 60)),
        heavy_direction=float(turn + rng.uniform(-20, 20)) % 360,
        direction_gain=float(rng.uniform(0.12, 0.25)),
        curvature_gain=float(rng.uniform(-0.2, 0.3)),
        tilt_x=float(rng.uniform(-35, 35)),
        tilt_y=float(rng.uniform(-35, 35)),
        tilt_gain=float(rng.uniform(6, 14)),
        tilt_phase=float(turn + 90 + rng.uniform(-20, 20)) % 360,
        twist=float(rng.uniform(60, 300)),
        twist_position=tuple(float(v) for v in rng.uniform(-25, 25, 5)),
        twist_gain=float(rng.uniform(8, 20)),
        twist_phase=float(turn + 180 + rng.uniform(-20, 20)) % 360,
        lag=float(rng.uniform(3, 10)),
        noise=float(rng.uniform(0.02, 0.05)),
    )


def _chaikin(points: np.ndarray, iterations: int) -> np.ndarray:
    """Corner cutting that keeps the end points (rounder corners per iteration)."""
    for _ in range(iterations):
        if len(points) < 3:
            return points
        a, b = points[:-1], points[1:]
        q, r = 0.75 * a + 0.25 * b, 0.25 * a + 0.75 * b
        points = np.vstack([points[:1], np.stack([q, r], axis=1).reshape(-1, 2)[1:-1], points[-1:]])
    return points


def _fine(points: np.ndarray, step: float = 0.5) -> np.ndarray:
    """The polyline resampled every ``step`` px of arc length."""
    return resample(points, step)[0]


def _smooth(values: np.ndarray, width: float) -> np.ndarray:
    """Gaussian smoothing along a sequence, ``width`` samples (edges held)."""
    if width <= 0 or len(values) < 3:
        return values
    radius = int(3 * width) + 1
    k = np.exp(-0.5 * (np.arange(-radius, radius + 1) / width) ** 2)
    k /= k.sum()
    pad = np.pad(values, [(radius, radius)] + [(0, 0)] * (values.ndim - 1), mode="edge")
    if values.ndim == 1:
        return np.convolve(pad, k, mode="valid")
    return np.stack([np.convolve(pad[:, c], k, mode="valid") for c in range(values.shape[1])], 1)


def _ar_noise(rng: np.random.Generator, n: int, sigma: float, memory: float = 0.97) -> np.ndarray:
    """A smooth random wobble: AR(1) noise ``y_i = m y_{i−1} + sqrt(1 − m²) e_i`` of
    standard deviation ``sigma`` (solved in closed form per block of 256 samples)."""
    e = rng.normal(0, sigma, n) * np.sqrt(1 - memory**2)
    out = np.empty(n)
    value = rng.normal(0, sigma)
    powers = memory ** np.arange(1, 257)
    for start in range(0, n, 256):
        block = e[start : start + 256]
        p = powers[: len(block)]
        out[start : start + len(block)] = p * (value + np.cumsum(block / p))
        value = out[start + len(block) - 1]
    return out


def pose_of(artist: PenArtist, path: np.ndarray, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """The artist's pose along a finely sampled path (0.5 px steps): pressure 0–1, tilt
    and twist in degrees; the truth a recording carries."""
    n = len(path)
    v = np.gradient(path, axis=0)
    heading = np.unwrap(np.arctan2(v[:, 1], v[:, 0]))
    lag = artist.lag / 0.5
    heading_s = _smooth(heading, lag)
    turn = np.gradient(_smooth(heading, 4.0)) / 0.5  # rad per px
    curvature = np.clip(_smooth(np.abs(turn), lag) * 20.0, 0, 1.5)
    s = np.arange(n) * 0.5
    ramp_in = 1 - (1 - np.minimum(s / artist.ramp_in, 1)) ** 2
    ramp_out = 1 - (1 - np.minimum((s[-1] - s) / artist.ramp_out, 1)) ** 2
    grip = rng.normal(0, 1, 4)
    rad = np.deg2rad
    pressure = (
        artist.pressure_base
        + artist.direction_gain * np.cos(heading_s - rad(artist.heavy_direction))
        + artist.curvature_gain * curvature
        + 0.03 * grip[0]
        + _ar_noise(rng, n, artist.noise)
    )
    pressure = np.clip(pressure, 0.05, 1.0) * (0.1 + 0.9 * ramp_in * ramp_out)
    tilt_x = (
        artist.tilt_x
        + artist.tilt_gain * np.cos(heading_s - rad(artist.tilt_phase))
        + 1.5 * grip[1]
        + _ar_noise(rng, n, 40 * artist.noise)
    )
    tilt_y = (
        artist.tilt_y
        + 0.7 * artist.tilt_gain * np.sin(heading_s - rad(artist.tilt_phase))
        + 1.5 * grip[2]
        + _ar_noise(rng, n, 40 * artist.noise)
    )
    u, w = path[:, 0] / PAGE[0] - 0.5, path[:, 1] / PAGE[1] - 0.5
    c = artist.twist_position
    twist = (
        artist.twist
        + 2 * (c[0] * u + c[1] * w + c[2] * u * u + c[3] * u * w + c[4] * w * w)
        + artist.twist_gain * np.sin(heading_s - rad(artist.twist_phase))
        + 2.0 * grip[3]
        + _ar_noise(rng, n, 60 * artist.noise)
    )
    return {
        "pressure": np.clip(pressure, 0.0, 1.0),
        "tilt_x": np.clip(tilt_x, -89.0, 89.0),
        "tilt_y": np.clip(tilt_y, -89.0, 89.0),
        "twist": np.mod(twist, 360.0),
        "curvature": curvature,
    }


def altitude_azimuth(tilt_x: np.ndarray, tilt_y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pointer Events' altitudeAngle and azimuthAngle (radians) of a tilt in degrees."""
    tx, ty = np.tan(np.deg2rad(tilt_x)), np.tan(np.deg2rad(tilt_y))
    azimuth = np.mod(np.arctan2(ty, tx), 2 * np.pi)
    altitude = np.arctan2(1.0, np.hypot(tx, ty))
    return altitude, azimuth


def _timed(artist: PenArtist, path: np.ndarray, curvature: np.ndarray, t0: float):
    """Indices of the fine path where the 140-Hz samples fall, and their times (ms)."""
    s = np.arange(len(path)) * 0.5
    ends = np.minimum(s, s[-1] - s)
    speed = artist.speed / (1.0 + 2.5 * curvature) * (0.3 + 0.7 * np.minimum(ends / 30, 1))
    t = np.concatenate([[0.0], np.cumsum(0.5 / speed[1:])])  # seconds along the path
    at = np.arange(0.0, t[-1], 1.0 / RATE_HZ)
    at = np.append(at, t[-1]) if t[-1] - at[-1] > 0.2 / RATE_HZ else at
    index = np.minimum(np.searchsorted(t, at), len(path) - 1)
    return index, t0 + 1000.0 * at


@cache
def _cursive():
    from HersheyFonts import HersheyFonts

    font = HersheyFonts()
    font.load_default_font("cursive")
    return font


def _glyph_strokes(text: str) -> list[np.ndarray]:
    """The cursive Hershey font's polylines of ``text`` (font units, y down)."""
    font = _cursive()
    return [np.asarray(s, np.float64) for s in font.strokes_for_text(text) if len(s) >= 2]


def _pangram_paths(artist: PenArtist, rng: np.random.Generator) -> list[np.ndarray]:
    """Polylines (page px) of the pangrams written line by line, in the artist's hand."""
    paths = []
    scale = artist.size / 21.0
    y, left, right = 110.0, 60.0, PAGE[0] - 60.0
    x = left
    for pangram in PANGRAMS:
        for word in pangram.split():
            strokes = _glyph_strokes(word)
            width = max(float(np.max(s[:, 0])) for s in strokes) * scale
            if x + width > right:
                x, y = left, y + 1.3 * artist.size
            for s in strokes:
                p = s * scale
                p[:, 0] -= artist.slant * p[:, 1]  # y down: shear tops to the right
                p += [x, y]
                paths.append(p)
            x += width + 0.6 * artist.size
        x, y = left, y + 1.3 * artist.size
    return paths


def _drawing_paths(artist: PenArtist, rng: np.random.Generator) -> list[np.ndarray]:
    """Loops, waves, spirals and zigzags scattered over the page."""
    paths = []
    for k in range(60):
        cx, cy = rng.uniform(150, PAGE[0] - 150), rng.uniform(150, PAGE[1] - 150)
        size = artist.size * rng.uniform(0.8, 2.0)
        t = np.linspace(0, 1, 80)
        shape = k % 4
        if shape == 0:  # loops along a line
            a = 2 * np.pi * 3 * t
            p = np.stack([t * 3 * size + 0.4 * size * np.cos(a), 0.4 * size * np.sin(a)], 1)
        elif shape == 1:  # a wave
            p = np.stack([t * 3 * size, 0.5 * size * np.sin(2 * np.pi * 1.5 * t)], 1)
        elif shape == 2:  # a spiral
            a = 2 * np.pi * 2.2 * t
            p = np.stack([size * t * np.cos(a), size * t * np.sin(a)], 1)
        else:  # a zigzag
            p = np.stack([np.linspace(0, 3 * size, 7), size * 0.5 * (np.arange(7) % 2)], 1)
        angle = rng.uniform(-0.6, 0.6)
        rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
        p = p @ rotation.T
        if rng.random() < 0.5:
            p = p[::-1]
        paths.append(p - p.mean(axis=0) + np.array([cx, cy]))
    return paths


def draw_page(artist: PenArtist, page: str, seed: int) -> dict:
    """A recording (docs/formats/pen.md) of the artist drawing ``page`` (:data:`PAGES`)."""
    if page not in PAGES:
        raise ValueError(f"page must be one of {', '.join(PAGES)}, not {page!r}")
    rng = np.random.default_rng(seed)
    polylines = (_pangram_paths if page == "pangram" else _drawing_paths)(artist, rng)
    strokes, t0 = [], 0.0
    for polyline in polylines:
        path = _fine(_chaikin(polyline, artist.roundness))
        if len(path) < 8:
            continue
        n = len(path)
        shake = np.stack([_ar_noise(rng, n, 0.6, 0.995) for _ in range(2)], 1)
        path = path + shake
        pose = pose_of(artist, path, rng)
        index, t = _timed(artist, path, pose["curvature"], t0)
        t0 = float(t[-1]) + 300.0
        altitude, azimuth = altitude_azimuth(pose["tilt_x"][index], pose["tilt_y"][index])
        strokes.append(
            {
                "pointer_type": "pen",
                "t": np.round(t, 3).tolist(),
                "x": np.round(path[index, 0], 3).tolist(),
                "y": np.round(path[index, 1], 3).tolist(),
                "pressure": np.round(pose["pressure"][index], 5).tolist(),
                "tilt_x": np.round(pose["tilt_x"][index], 4).tolist(),
                "tilt_y": np.round(pose["tilt_y"][index], 4).tolist(),
                "twist": np.round(pose["twist"][index], 4).tolist(),
                "altitude": np.round(altitude, 6).tolist(),
                "azimuth": np.round(azimuth, 6).tolist(),
            }
        )
    return {
        "schema": SCHEMA_VERSION,
        "artist": artist.name,
        "page": page,
        "prompt": " / ".join(PANGRAMS) if page == "pangram" else "loops, waves, spirals, zigzags",
        "source": "simulator",
        "surface": list(PAGE),
        "revision": 0,
        "strokes": strokes,
    }


def sample_recordings(sample_pen: dict) -> dict[str, tuple[PenArtist, dict[str, dict]]]:
    """The sample artists of ``params.yaml: sample_pen`` and their pages' recordings:
    artist k draws from seed ``seed + 100 k``, its p-th page from ``seed + 100 k + p + 1``."""
    seed = int(sample_pen["seed"])
    out = {}
    for k, name in enumerate(sample_pen["artists"]):
        artist = pen_artist(name, seed + 100 * k, k)
        pages = {
            page: draw_page(artist, page, seed + 100 * k + p + 1)
            for p, page in enumerate(sample_pen["pages"])
        }
        out[name] = (artist, pages)
    return out
