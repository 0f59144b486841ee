"""Single-stroke synthesis from a stroke library (dissertation §3.6).

``Brush(library).stroke(points, pressure, width, color)``:

1. the query: samples at the library's spacing, ribs of ``width × pressure``, §3.6.1
   features (:mod:`pipeline.runtime.query`);
2. piecewise matching: the optimal sequence of exemplar samples
   (:mod:`pipeline.runtime.matching`);
3. warping: each matched segment, extended a few samples into its neighbours, maps every
   query pixel ``(s, v)`` to the exemplar point on its own rib at the matched sample, where
   lightness and coverage are sampled by cubic B-splines (§3.6.2, through the uv the ribs
   define);
4. merging: where segments overlap, lightness cross-fades linearly (§3.6.2's alpha
   blending, weighted by each segment's coverage), and coverage changes hands at a seam
   that wanders along the stroke, streak by streak (:func:`seam_weight`);
5. colour (§3.6): ``L_f = L`` of the exemplar, ``a_f = χ a_t``, ``b_f = χ b_t`` with
   ``χ = (100 − L) / 100`` for the target colour ``(L_t, a_t, b_t)``; or ``shading="flat"``
   (the target colour itself, the exemplar giving coverage only — a glaze).

Deterministic: a seam's wander is seeded by its place on the query; the same call gives
the same arrays.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.ndimage import map_coordinates, median_filter

from pipeline.library.reader import Library, LibraryError
from pipeline.runtime import mipmap
from pipeline.runtime.colour import parse_colour
from pipeline.runtime.matching import (
    DEFAULT_WEIGHTS,
    Match,
    MatchingWeights,
    build_index,
    normalise,
    optimal_sequence,
)
from pipeline.runtime.query import (
    Query,
    check_path,
    left_normals,
    make_query,
    pixels_uv,
    query_pixels,
    typical_thickness,
)

STROKE_KINDS = ("shape", "decorative")
EXTENSION = 3
"""Samples a segment reaches into its neighbours; the cross-fade runs over the overlap."""
PROFILE_POINTS = 7
"""Lightness samples across a rib: the appearance a jump compares (§3.6.1)."""
SEAM_REACH = 8.0
"""Samples either side of a boundary its seam may wander (:func:`seam_weight`)."""
STREAK_PX = 3.0
"""Exemplar px across the stroke between the random places where streaks end at a seam."""
STREAK_CELLS = 1000
"""Streak cells each side of the spine: 3000 exemplar px, wider than any exemplar."""
SEAM_FEATHER = 0.35
"""Query samples over which a seam between two segments fades (half of it each side)."""
SHADINGS = ("exemplar", "flat")
PAPER_LAB = np.array([100.0, 0.0, 0.0])
RIB_MEDIAN = 5
"""Exemplar samples over which the warp's rib lengths are median-filtered (:func:`warp_ribs`)."""


def seam_weight(
    s: np.ndarray, v: np.ndarray, across: np.ndarray, boundary: float, reach: float
) -> np.ndarray:
    """Weight of the segment that ends at ``boundary`` (a query sample position) against
    the one that starts there, at rib position ``v`` (−1 one edge, +1 the other),
    ``across`` exemplar px from the spine.

    The seam does not cross the stroke straight: its position wanders up to ``reach``
    samples either side of the boundary, half of it smoothly with ``v`` (three sines of
    random phase) and half streak by streak (a random value every :data:`STREAK_PX` across,
    interpolated between them), reproducibly per boundary; it fades over
    :data:`SEAM_FEATHER` samples. Each streak of the medium ends at its own place, as
    bristles touch down one by one (a seam straight across would cut a dry stretch off
    square against a solid one); a fade across the whole overlap would average two unlike
    textures into a pale, smooth band (§3.6.2).

    >>> w = seam_weight(np.array([0.0, 10.0, 20.0]), np.zeros(3), np.zeros(3), 10.0, 8.0)
    >>> bool(w[0] == 1.0 and w[2] == 0.0)
    True
    """
    rng = np.random.default_rng(round(4 * boundary))
    phases = rng.uniform(0.0, 2 * np.pi, 3)
    smooth = sum(
        amp * np.sin(freq * np.pi * v + phase)
        for amp, freq, phase in zip((0.5, 0.3, 0.2), (1.3, 3.1, 6.7), phases, strict=True)
    )
    cells = rng.uniform(-1.0, 1.0, 2 * STREAK_CELLS + 1)
    cell = np.clip(across / STREAK_PX + STREAK_CELLS, 0, 2 * STREAK_CELLS)
    streaks = np.interp(cell, np.arange(2 * STREAK_CELLS + 1), cells)
    at = boundary + reach * 0.5 * (smooth + streaks)
    return np.clip(0.5 - (s - at) / SEAM_FEATHER, 0.0, 1.0)


def seam_reaches(segments: tuple[tuple[int, int], ...]) -> list[float]:
    """How far (samples) each boundary's seam may wander: :data:`SEAM_REACH`, or less
    beside a short segment, so that a segment's two seams never cross.

    >>> seam_reaches(((0, 39), (40, 44), (45, 99)))
    [2.0, 2.0]
    """
    lengths = [b - a + 1 for a, b in segments]
    return [
        min(SEAM_REACH, 0.5 * (min(first, second) - 1))
        for first, second in itertools.pairwise(lengths)
    ]


@dataclass(frozen=True)
class Stroke:
    """A synthesised stroke over the canvas window starting at ``origin`` (x, y) px.

    ``coverage`` is paint coverage in [0, 1]; ``uv`` the query's parameterisation (NaN
    outside); ``segments`` which exemplar samples each query segment used. The colours are
    kept per pixel of the stroke (``pixels``: rows and columns in the window): ``pixel_Lab``
    the colour of the stroke on white paper (C_f of §3.6), ``pixel_solid`` the colour the
    paint has where it covers fully (what a compositor lays over the canvas with
    ``coverage``); :attr:`Lab` and :attr:`solid` are them as window images.
    """

    origin: tuple[int, int]
    coverage: np.ndarray
    uv: np.ndarray
    segments: tuple[dict, ...]
    match: Match
    query: Query
    pixels: tuple[np.ndarray, np.ndarray]
    pixel_Lab: np.ndarray
    pixel_solid: np.ndarray
    solid_elsewhere: np.ndarray
    """The solid colour off the stroke's pixels: the paper, or a flat stroke's colour."""

    @property
    def shape(self) -> tuple[int, int]:
        return self.coverage.shape

    @cached_property
    def Lab(self) -> np.ndarray:
        """``(h, w, 3)`` colour on white paper; the paper off the stroke."""
        return self._image(PAPER_LAB, self.pixel_Lab)

    @cached_property
    def solid(self) -> np.ndarray:
        """``(h, w, 3)`` solid colour of the paint."""
        return self._image(self.solid_elsewhere, self.pixel_solid)

    def _image(self, elsewhere: np.ndarray, on_pixels: np.ndarray) -> np.ndarray:
        image = np.tile(elsewhere, (*self.shape, 1))  # (a broadcast copy takes 5x as long)
        image[self.pixels] = on_pixels
        return image


def interp_rows(points: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Points ``(n, 2)`` linearly interpolated at fractional indices ``at``."""
    k = np.arange(len(points))
    return np.stack([np.interp(at, k, points[:, c]) for c in range(2)], axis=1)


def warp_ribs(samples) -> tuple[np.ndarray, np.ndarray]:
    """An exemplar's rib ends (left, right) as the warp maps them: each side's length
    median-filtered over :data:`RIB_MEDIAN` samples along the spine.

    A rib runs from the spine to the mask's edge, and on a dry stroke that edge jumps
    between a bristle's tip and a gap from one sample to the next (38, 13, 1, 28 px on one
    scanned stroke); mapped end to end onto the query's even ribs, every streak near the
    edge would zigzag with those jumps. Filtered, the jumps stay in the image as the
    edge's own raggedness (§3.6.2).

    >>> from types import SimpleNamespace
    >>> x = np.stack([np.arange(5.0), np.zeros(5)], axis=1)
    >>> l = x + [[0, 3], [0, 3], [0, 9], [0, 3], [0, 3]]
    >>> left, right = warp_ribs(SimpleNamespace(x=x, l=l, r=x - [0, 2]))
    >>> left[:, 1].tolist(), right[:, 1].tolist()
    ([3.0, 3.0, 3.0, 3.0, 3.0], [-2.0, -2.0, -2.0, -2.0, -2.0])
    """
    left_normal = left_normals(samples.x)
    ends = []
    for end, normal in ((samples.l, left_normal), (samples.r, -left_normal)):
        rib = end - samples.x
        length = np.linalg.norm(rib, axis=1)
        # A rib of no length has no direction of its own: the spine's normal stands in.
        direction = np.where(
            (length > 0.5)[:, None], rib / np.maximum(length, 1e-9)[:, None], normal
        )
        filtered = median_filter(length, RIB_MEDIAN, mode="nearest")
        ends.append(samples.x + direction * filtered[:, None])
    return ends[0], ends[1]


class Brush:
    """A stroke library ready to paint: its samples indexed for matching (§3.6.1)."""

    def __init__(
        self,
        library: Library,
        exclude: tuple[str, ...] = (),
        weights: MatchingWeights = DEFAULT_WEIGHTS,
    ):
        if library.kind not in STROKE_KINDS:
            raise LibraryError(
                library.path,
                f"a {library.kind!r} library holds no strokes to paint with",
                f"give a Brush a library of kind {' or '.join(STROKE_KINDS)}",
            )
        self.library = library
        self.weights = weights
        self.exemplars = [e for e in library.exemplars if e.id not in set(exclude)]
        if not self.exemplars:
            raise LibraryError(library.path, "no exemplars left to paint with", "exclude fewer")
        # Cubic B-spline coefficients of every exemplar's lightness and alpha, by mipmap
        # level (level 0 now, the coarser ones when a stroke first needs them): the warp
        # samples them at fractional positions, where bilinear sampling would blur the
        # medium's grain (up to half its contrast between pixels).
        self._levels: list[dict[int, tuple[np.ndarray, np.ndarray]]] = [{} for _ in self.exemplars]
        for e in range(len(self.exemplars)):
            self._level(e, 0)
        features, thickness, profiles, steps = [], [], [], []
        for e in self.exemplars:
            lightness = e.lightness
            s = e.samples
            features.append(e.features)
            thickness.append(s.thickness)
            t = np.linspace(0.0, 1.0, PROFILE_POINTS)[None, :, None]
            across = s.r[:, None, :] + t * (s.l - s.r)[:, None, :]  # (n, P, 2) x, y
            profiles.append(
                map_coordinates(
                    lightness, [across[..., 1].ravel(), across[..., 0].ravel()], order=1, cval=1.0
                ).reshape(len(s.x), PROFILE_POINTS)
            )
            steps.append(np.linalg.norm(np.diff(s.x, axis=0), axis=1))
        self.ribs = [warp_ribs(e.samples) for e in self.exemplars]
        # Each spine's derivative per sample: its direction, and the exemplar px per sample.
        self._spine_gradients = [np.gradient(e.samples.x, axis=0) for e in self.exemplars]
        self.sample_steps = [np.linalg.norm(g, axis=1) for g in self._spine_gradients]
        self.index = build_index(features, thickness, profiles, weights)
        self.spacing = float(np.median(np.concatenate(steps)))
        self.median_thickness = float(np.median(np.concatenate(thickness)))

    def stroke(
        self,
        points,
        pressure=None,
        width: float | None = None,
        color="#1e1e1e",
        shading: str = "exemplar",
        hand=None,
        naive: bool = False,
    ) -> Stroke:
        """Synthesise a stroke along ``points`` (canvas px).

        Parameters
        ----------
        points
            ``(m, 2)`` path, canvas px.
        pressure
            ``(m,)`` in [0, 1] (default 1): the thickness is ``width × pressure``.
        width
            Full thickness at pressure 1, px (default: the library's median thickness).
        color
            ``"#rrggbb"``, an sRGB triple in [0, 1] or ``("lab", L, a, b)``.
        shading
            ``"exemplar"`` (§3.6 colouring by the exemplar's lightness) or ``"flat"``.
        hand
            A :class:`pipeline.runtime.hand.Hand`: where no pressure is given (a mouse), the
            pressure its pen library's artist would have used along this path (§2.5).
        naive
            Paint the baseline of §3.8's study instead: the library's longest exemplar
            stretched along the whole path (no matching).

        Raises
        ------
        ValueError
            An empty path, a single point, NaN coordinates, bad pressure, width or colour.
        """
        points, pressure, width, scale = self._inputs(points, pressure, width, hand)
        if shading not in SHADINGS:
            raise ValueError(f"shading must be one of {', '.join(SHADINGS)}")
        target = parse_colour(color)
        query = make_query(points, pressure, width, self.spacing * scale)
        if naive:
            match = self._stretched(len(query))
        else:
            features = normalise(query.features, float(np.median(query.thickness)), self.weights)
            match = optimal_sequence(
                self.index, features, query.features[:, 7], self.weights
            )  # feature 7: the filtered turning angle at the sample itself
        pixels = query_pixels(query, None)
        lightness, coverage = self._warp(query, match, pixels)
        x0, y0 = int(pixels.cols.min()), int(pixels.rows.min())
        h, w = int(pixels.rows.max()) - y0 + 1, int(pixels.cols.max()) - x0 + 1
        rows, cols = pixels.rows - y0, pixels.cols - x0
        cov = np.zeros((h, w), np.float32)
        cov[rows, cols] = coverage
        uv = pixels_uv(query, pixels, (x0, y0), (h, w))
        # Colours per stroke pixel only: two (h, w, 3) images were 14 MB of fresh pages per
        # stroke, and the canvas composites pixel by pixel anyway.
        if shading == "exemplar":
            L = 100.0 * lightness
            chroma = (100.0 - L) / 100.0
            on = np.stack([L, chroma * target[1], chroma * target[2]], axis=-1)
            a = np.maximum(coverage, 0.05)[:, None]
            top = (on - (1.0 - a) * PAPER_LAB) / a
            top[:, 0] = np.clip(top[:, 0], 0.0, 100.0)
            elsewhere = PAPER_LAB
        else:
            on = coverage[:, None] * target + (1.0 - coverage[:, None]) * PAPER_LAB
            top = np.tile(target, (len(coverage), 1))
            elsewhere = np.asarray(target, np.float64)
        segments = tuple(
            {
                "query_samples": [a, b],
                "exemplar": self.exemplars[int(match.exemplar[a])].id,
                "exemplar_samples": [int(match.sample[a]), int(match.sample[b])],
            }
            for a, b in match.segments
        )
        return Stroke((x0, y0), cov, uv, segments, match, query, (rows, cols), on, top, elsewhere)

    def _inputs(self, points, pressure, width, hand) -> tuple[np.ndarray, np.ndarray, float, float]:
        """The checked path, pressure (a ``hand``'s where none is given) and width, and the
        texture scale: the stroke's typical thickness over the library's median. Texture
        scales with it along the stroke as across it (a query twice the library's
        thickness takes one exemplar sample per two spacings)."""
        if hand is not None and pressure is None:
            pressure = hand.pressure(points)
        points, pressure = check_path(points, pressure)
        width = self.median_thickness if width is None else float(width)
        if not np.isfinite(width) or width <= 0:
            raise ValueError(f"width must be a positive number of px, not {width!r}")
        scale = max(typical_thickness(points, pressure, width), 1.0) / self.median_thickness
        return points, pressure, width, scale

    def _level(self, e: int, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Exemplar ``e``'s lightness and alpha at mipmap level ``k``
        (:func:`pipeline.runtime.mipmap.level_image`), made on first use."""
        levels = self._levels[e]
        if k not in levels:
            exemplar = self.exemplars[e]
            levels[k] = tuple(
                mipmap.level_image(a, k) for a in (exemplar.lightness, exemplar.alpha)
            )
        return levels[k]

    def _tangents(self, e: int, at: np.ndarray) -> np.ndarray:
        """Unit tangents of exemplar ``e``'s spine at the fractional samples ``at``."""
        tangent = interp_rows(self._spine_gradients[e], at)
        return tangent / np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-9)

    def _footprint(
        self,
        e: int,
        idx: np.ndarray,
        beta: np.ndarray,
        per_px: float,
        query: Query,
        pixel: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    ) -> mipmap.Footprint | None:
        """Where a segment's pixels read exemplar ``e`` (None: once each at level 0, where
        no pixel spans more than :data:`pipeline.runtime.mipmap.UNFILTERED_RATE` exemplar
        px either way). Exemplar px per query px along the stroke: ``per_px`` (exemplar
        samples per query px) times the exemplar's step; across it: the pixel's side's rib
        over the query's half-thickness; both per query sample ``idx`` (matched to the
        exemplar samples ``beta``) and interpolated to the pixels, ``pixel`` being each
        one's ``s``, ``v``, exemplar sample ``at`` and rib vector."""
        s_use, v_use, at, rib = pixel
        steps = self.sample_steps[e]
        along = per_px * np.interp(beta, np.arange(len(steps)), steps)
        half = np.maximum(0.5 * query.thickness[idx], 1e-6)
        x = interp_rows(self.exemplars[e].samples.x, beta)
        across = [np.linalg.norm(interp_rows(r, beta) - x, axis=1) / half for r in self.ribs[e]]
        if max(along.max(), *(a.max() for a in across)) <= mipmap.UNFILTERED_RATE:
            return None
        along_px = np.interp(s_use, idx, along)
        across_px = np.where(v_use >= 0, *(np.interp(s_use, idx, a) for a in across))
        short, long = np.minimum(along_px, across_px), np.maximum(along_px, across_px)
        level = mipmap.level_of_rate(short)
        taps = mipmap.taps(short, long)
        tapped = np.flatnonzero(taps > 1)
        # The long axis of the tapped pixels: across along their rib, or along the spine.
        ribs = rib[tapped] / np.maximum(np.linalg.norm(rib[tapped], axis=1, keepdims=True), 1e-9)
        across_wins = (across_px[tapped] >= along_px[tapped])[:, None]
        direction = np.where(across_wins, ribs, self._tangents(e, at[tapped]))
        return mipmap.Footprint(
            level if level.any() else None, tapped, taps[tapped], direction * long[tapped, None]
        )

    def _stretched(self, n: int) -> Match:
        """The longest exemplar's samples spread evenly over ``n`` query samples."""
        longest = int(np.argmax([len(e.samples.x) for e in self.exemplars]))
        length = len(self.exemplars[longest].samples.x)
        picks = np.round(np.linspace(0, length - 1, n)).astype(np.int64)
        first = int(np.flatnonzero(self.index.exemplar == longest)[0])
        return Match(first + picks, np.full(n, longest), picks, ((0, n - 1),), 0.0)

    def _warp(self, query: Query, match: Match, pixels) -> tuple[np.ndarray, np.ndarray]:
        """Lightness and coverage per query pixel: warped segments, merged (§3.6.2).

        Lightness cross-fades linearly over each overlap, weighted by coverage, so that
        where one segment has paper its lightness does not pale the other's paint.
        Coverage is taken from either side of :func:`seam_weight`'s seam: paint is there
        or not, as in the exemplars; a linear fade of two unlike coverages (a bristle gap
        on one side, paint on the other) would lay a translucent band neither has.
        """
        n = len(query)
        # A cap reaches past the exemplar's end sample as far as the query's past its own,
        # in exemplar px (the texture scale is the query's sample step over the library's):
        # the exemplar's own tip, where its end rib is often a pixel or two wide.
        step = float(np.median(np.linalg.norm(np.diff(query.x, axis=0), axis=1)))
        half_px = 0.5 * query.thickness * self.spacing / max(step, 1e-9)
        # Sums over segments, w the linear cross-fade's weights and w' the seams':
        # Σ w, Σ w l, Σ w α, Σ w α l, Σ w', Σ w' α.
        sums = np.zeros((6, len(pixels.s)))
        reaches = seam_reaches(match.segments)
        for k, (a, b) in enumerate(match.segments):
            e = int(match.exemplar[a])
            samples = self.exemplars[e].samples
            rib_l, rib_r = self.ribs[e]
            # Samples warped: the overlaps, and as far as either seam wanders.
            before = max(EXTENSION, reaches[k - 1] + 1) if k > 0 else 0
            after = max(EXTENSION, reaches[k] + 1) if k < len(reaches) else 0
            lo, hi = max(a - int(np.ceil(before)), 0), min(b + int(np.ceil(after)), n - 1)
            idx = np.arange(lo, hi + 1)
            # The segment's exemplar samples spread evenly over its query samples (a repeat
            # or a skip stretches the whole segment a little, never one sample a lot).
            first, last = float(match.sample[a]), float(match.sample[b])
            rate = (last - first) / (b - a) if b > a else 1.0
            beta = first + rate * (idx - a)
            beta = np.clip(beta, 0, len(samples.x) - 1)
            use = np.flatnonzero((pixels.s >= lo) & (pixels.s <= hi))
            s_use, v_use = pixels.s[use], pixels.v[use]
            ramp_in = np.clip((s_use - (a - EXTENSION)) / EXTENSION, 0, 1) if a > 0 else 1.0
            ramp_out = np.clip(((b + EXTENSION) - s_use) / EXTENSION, 0, 1) if b < n - 1 else 1.0
            across = v_use * np.interp(s_use, np.arange(n), half_px)
            seam_in = 1 - seam_weight(s_use, v_use, across, a - 0.5, reaches[k - 1]) if k else 1.0
            seam_out = (
                seam_weight(s_use, v_use, across, b + 0.5, reaches[k]) if k < len(reaches) else 1.0
            )
            fade = np.broadcast_to(np.minimum(ramp_in, ramp_out), s_use.shape)
            seam = np.broadcast_to(np.minimum(seam_in, seam_out), s_use.shape)
            keep = np.flatnonzero((fade > 0) | (seam > 0))  # the pixels it paints or tones
            if len(keep) == 0:
                continue
            use, s_use, v_use, fade, seam = (q[keep] for q in (use, s_use, v_use, fade, seam))
            at = np.interp(s_use, idx, beta)
            x = interp_rows(samples.x, at)
            v = v_use[:, None]
            left, right = interp_rows(rib_l, at) - x, interp_rows(rib_r, at) - x
            side_rib = np.where(v >= 0, left, right)
            pos = x + np.abs(v) * side_rib
            beyond = pixels.beyond[use]
            if beyond.any():  # end caps continue past the exemplar sample along its spine
                tangent = self._tangents(e, at)
                pos += (beyond * np.interp(s_use, np.arange(n), half_px))[:, None] * tangent
            where = self._footprint(e, idx, beta, rate / step, query, (s_use, v_use, at, side_rib))
            lightness, alpha = (
                np.clip(
                    mipmap.sample(
                        lambda k, i=i, e=e: self._level(e, k)[i], pos[:, 1], pos[:, 0], where
                    ),
                    0.0,
                    1.0,
                )
                for i in (0, 1)
            )
            # Past the cross-fade, where this segment's seam reaches, its paint keeps its
            # own lightness.
            tone = fade + 1e-3 * seam
            sums[:, use] += (
                tone,
                tone * lightness,
                tone * alpha,
                tone * alpha * lightness,
                seam,
                seam * alpha,
            )
        w, wl, wa, wal, w_seam, w_seam_a = sums
        out_l, out_a = np.ones(len(pixels.s)), np.zeros(len(pixels.s))
        inked, plain, cut = wa > 1e-6, (w > 0) & (wa <= 1e-6), w_seam > 0
        out_l[inked] = wal[inked] / wa[inked]
        out_l[plain] = wl[plain] / w[plain]
        out_a[cut] = w_seam_a[cut] / w_seam[cut]
        return out_l, out_a
