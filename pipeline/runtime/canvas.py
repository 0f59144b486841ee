"""A canvas to paint synthesised strokes on, with pigment compositing (§3.6, §5.5).

The canvas holds CIELAB per pixel (starting as the paper) and the coverage painted so
far. ``paint(stroke)`` lays the stroke's solid colour over the canvas with its coverage
(plain alpha compositing), or, with a :class:`Pigment`, asks a pigment library's fitted
model (``alpha``, ``rbf`` or ``km``, §5.5) what the paint glazed over the canvas colour
looks like and lays that down with the stroke's coverage. With a smear library the stroke
drags the paint it crosses along (§3.7.5); ``smudge(points, library, width)`` smudges the
paint along a transparent tool's path (§3.7.6): it lifts paint where its exemplar took
some and lays it down where the exemplar left it.

Between :meth:`Canvas.begin_patch` and :meth:`Canvas.end_patch` the canvas keeps what
every pixel it changes held before: a :class:`Patch` that :meth:`Canvas.restore` puts back
(an undo that costs one stroke, not the replay of a whole painting).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.library.reader import Library, LibraryError
from pipeline.pigment.prediction import PigmentModel
from pipeline.png import write_png
from pipeline.runtime.brush import Stroke
from pipeline.runtime.colour import Lab_to_srgb, parse_colour
from pipeline.runtime.interaction import Interaction
from pipeline.runtime.query import Query, check_path, make_query, pixels_uv, query_pixels

MIN_COVERAGE = 0.01
"""Pixels a stroke covers less than this are left alone."""
SMUDGE_SPACING_PX = 6.0
"""Sample spacing of a smudge tool's path (the vectorize stage's spine spacing)."""
LAYERS = ("Lab", "coverage", "beneath", "beneath_coverage")
"""What a canvas holds per pixel (everything a stroke may change)."""


@dataclass(frozen=True)
class Patch:
    """Pixels of a canvas (``rows``, ``cols``) and what each layer (:data:`LAYERS`) held
    there before they were painted on."""

    rows: np.ndarray
    cols: np.ndarray
    values: tuple[np.ndarray, ...]

    @property
    def window(self) -> tuple[int, int, int, int]:
        """``(x0, y0, x1, y1)`` around the pixels (one pixel where there are none)."""
        if len(self.rows) == 0:
            return 0, 0, 1, 1
        return (
            int(self.cols.min()),
            int(self.rows.min()),
            int(self.cols.max()) + 1,
            int(self.rows.max()) + 1,
        )

    @property
    def nbytes(self) -> int:
        """Memory the patch holds."""
        return self.rows.nbytes + self.cols.nbytes + sum(v.nbytes for v in self.values)


class Pigment:
    """A pigment library's model, ready to composite (``method``: alpha, rbf or km)."""

    def __init__(self, library: Library, method: str = "km"):
        self.model = PigmentModel(library.pigment_model(method))
        self.method = method

    def composite(self, fg: np.ndarray, bg: np.ndarray) -> np.ndarray:
        """CIELAB of paint ``fg`` (its colour on white) glazed over ``bg`` (``(m, 3)`` each)."""
        # Per-query refinement (Eq. 5.20-5.21) re-fits the model per distinct colour: far
        # too slow for every canvas pixel, so the canvas composites with the fitted model.
        options = {"refine": False} if self.method == "km" else {}
        return self.model.predict(fg, bg, **options)


class Canvas:
    """``height × width`` pixels of CIELAB, initially the paper colour.

    ``coverage`` is how much paint a pixel holds (0 … 1); ``beneath`` and
    ``beneath_coverage`` what the pixel held before the last paint laid on it (the paper
    and 0 until then): what a smudge uncovers where it lifts that paint off.
    """

    def __init__(self, width: int, height: int, paper="#ffffff"):
        if int(width) < 1 or int(height) < 1:
            raise ValueError(f"a canvas needs a positive size, not {width}×{height}")
        self.paper = np.asarray(parse_colour(paper), np.float64)
        self.Lab = np.tile(self.paper, (int(height), int(width), 1))
        self.coverage = np.zeros((int(height), int(width)), np.float32)
        # float32: what lies beneath only ever shows through a smudge, and the canvas's
        # memory grows by half instead of doubling.
        self.beneath = self.Lab.astype(np.float32)
        self.beneath_coverage = np.zeros_like(self.coverage)
        self._recorded: list[tuple[tuple[slice, slice], tuple[np.ndarray, ...]]] | None = None

    @property
    def shape(self) -> tuple[int, int]:
        return self.coverage.shape

    def window(self, stroke: Stroke) -> tuple[tuple[slice, slice], tuple[slice, slice]]:
        """The canvas's (rows, cols) slices a stroke covers, and the same in the stroke's
        own window; a ValueError for a stroke entirely off the canvas."""
        x0, y0 = stroke.origin
        h, w = stroke.shape
        H, W = self.shape
        cx0, cy0, cx1, cy1 = max(x0, 0), max(y0, 0), min(x0 + w, W), min(y0 + h, H)
        if cx1 <= cx0 or cy1 <= cy0:
            raise ValueError(
                f"the stroke (x {x0}..{x0 + w}, y {y0}..{y0 + h}) lies off the {W}×{H} canvas"
            )
        canvas = (slice(cy0, cy1), slice(cx0, cx1))
        local = (slice(cy0 - y0, cy1 - y0), slice(cx0 - x0, cx1 - x0))
        return canvas, local

    def begin_patch(self) -> None:
        """Start keeping what the pixels painted from now on held (:meth:`end_patch`)."""
        self._recorded = []

    def _remember(self, window: tuple[slice, slice]) -> None:
        """Keep ``window``'s layers before it is painted on, while a patch is open."""
        if self._recorded is not None:
            self._recorded.append((window, tuple(getattr(self, k)[window].copy() for k in LAYERS)))

    def end_patch(self) -> Patch:
        """The pixels changed since :meth:`begin_patch`, with what they held before it."""
        recorded, self._recorded = self._recorded or [], None
        if not recorded:  # nothing was painted (a stroke refused before it was laid)
            nothing = np.zeros(0, np.int32)
            layers = tuple(np.zeros((0, *getattr(self, k).shape[2:])) for k in LAYERS)
            return Patch(nothing, nothing, layers)
        if len(recorded) == 1:
            box, before = recorded[0][0], list(recorded[0][1])
        else:
            y0 = min(w[0].start for w, _ in recorded)
            x0 = min(w[1].start for w, _ in recorded)
            y1 = max(w[0].stop for w, _ in recorded)
            x1 = max(w[1].stop for w, _ in recorded)
            box = (slice(y0, y1), slice(x0, x1))
            before = [getattr(self, k)[box].copy() for k in LAYERS]
            # Latest first, so each pixel ends with what it held before the first change.
            for (rows, cols), values in reversed(recorded):
                local = (
                    slice(rows.start - y0, rows.stop - y0),
                    slice(cols.start - x0, cols.stop - x0),
                )
                for layer, old in zip(before, values, strict=True):
                    layer[local] = old
        y0, x0 = box[0].start, box[1].start
        changed = np.zeros(before[1].shape, bool)
        for k, old in zip(LAYERS, before, strict=True):
            differs = getattr(self, k)[box] != old
            changed |= differs.any(axis=-1) if differs.ndim == 3 else differs
        r, c = np.nonzero(changed)
        values = tuple(old[r, c] for old in before)
        return Patch((r + y0).astype(np.int32), (c + x0).astype(np.int32), values)

    def restore(self, patch: Patch) -> None:
        """Put back what a :class:`Patch`'s pixels held."""
        for k, old in zip(LAYERS, patch.values, strict=True):
            getattr(self, k)[patch.rows, patch.cols] = old

    def _regions(self, uv: np.ndarray, query, interaction: Interaction, canvas, origin):
        """The interaction regions of a stroke's window, in ascending u."""
        spine = query.x - np.asarray(origin, np.float64)
        return interaction.regions(uv, self.coverage[canvas], self.Lab[canvas], spine)

    def paint(
        self,
        stroke: Stroke,
        pigment: Pigment | None = None,
        smear: Interaction | None = None,
        opacity: float = 1.0,
    ) -> list[str]:
        """Lay a stroke on the canvas (plain alpha compositing, or through ``pigment``),
        its coverage × ``opacity`` (a thinner layer of the same paint).

        With a ``smear`` library the paint the stroke crosses is dragged into it (§3.7.5):
        per interaction region in ascending u, ``Cⁿ = αₙ C_bⁿ + (1 − αₙ) Cⁿ⁻¹`` from the
        stroke's own colour ``C⁰ = C_f``. Returns the smear exemplars used, in u order.

        Raises
        ------
        ValueError
            A stroke entirely off the canvas.
        """
        canvas, local = self.window(stroke)
        self._remember(canvas)
        # The stroke's own pixels, in the window's coordinates (indices: faster than masks).
        rows, cols = stroke.pixels
        cover = stroke.coverage[rows, cols]
        rows, cols = rows - local[0].start, cols - local[1].start
        h, w = canvas[0].stop - canvas[0].start, canvas[1].stop - canvas[1].start
        # The stroke's pixels are its own (at opacity 1), however thin the layer.
        laid = (cover >= MIN_COVERAGE) & (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
        on, cover = (rows[laid], cols[laid]), cover[laid] * opacity
        window = self.Lab[canvas]
        bg = window[on]
        fg = stroke.pixel_solid[laid]
        used = []
        if smear is not None:
            origin = (canvas[1].start, canvas[0].start)
            for region in self._regions(stroke.uv[local], stroke.query, smear, canvas, origin):
                share = region.alpha[on][:, None]
                fg = share * region.colour[on] + (1.0 - share) * fg
                used.append(region.exemplar)
        top = fg if pigment is None else pigment.composite(fg, bg)
        self.beneath[canvas][on] = bg
        self.beneath_coverage[canvas][on] = self.coverage[canvas][on]
        window[on] = bg + cover[:, None] * (top - bg)
        laid_coverage = stroke.coverage[local] * opacity
        np.maximum(self.coverage[canvas], laid_coverage, out=self.coverage[canvas])
        return used

    def tool_window(
        self, points, width: float, pressure=None
    ) -> tuple[Query, tuple[slice, slice], np.ndarray]:
        """A smudging tool's path as a query, the canvas (rows, cols) slices it reaches and
        ``(h, w, 2)`` (u, v) over them (NaN off the tool).

        Raises
        ------
        ValueError
            A bad path, width or pressure, or a path entirely off the canvas.
        """
        points, pressure = check_path(points, pressure)
        if not np.isfinite(width) or width <= 0:
            raise ValueError(f"a smudge needs a positive width in px, not {width!r}")
        query = make_query(points, pressure, float(width), SMUDGE_SPACING_PX)
        pixels = query_pixels(query, self.shape)
        if len(pixels.rows) == 0:
            raise ValueError(f"the smudge path lies off the {self.shape[1]}×{self.shape[0]} canvas")
        y0, x0 = int(pixels.rows.min()), int(pixels.cols.min())
        y1, x1 = int(pixels.rows.max()) + 1, int(pixels.cols.max()) + 1
        uv = pixels_uv(query, pixels, (x0, y0), (y1 - y0, x1 - x0), np.float64)
        return query, (slice(y0, y1), slice(x0, x1)), uv

    def smudge(
        self, points, smudge: Interaction, width: float, pressure=None, opacity: float = 1.0
    ) -> list[str]:
        """Smudge the canvas along a path with a transparent tool ``width`` px wide (§3.7.6).

        Per interaction region in ascending u, the share of paint the tool takes (the
        warped operator's negative part) is lifted off the last paint laid there, uncovering
        what lay beneath it (:attr:`beneath`: the paper under a single layer), then the
        region's integrated background colour C_b is laid onto the canvas with alpha = the
        operator's positive part; both × the warped blending-attenuation mask, fading out
        at the tool's edges; both × ``opacity`` (a lighter touch). Returns the smudge
        exemplars used, in u order.

        Raises
        ------
        LibraryError
            ``smudge`` was made from a smear library.
        ValueError
            A bad path, width or pressure, or a path entirely off the canvas.
        """
        if smudge.kind != "smudge":
            raise LibraryError(
                smudge.path, f"a {smudge.kind!r} library cannot smudge", "open a smudge library"
            )
        query, canvas, uv = self.tool_window(points, width, pressure)
        self._remember(canvas)
        x0, y0 = canvas[1].start, canvas[0].start
        used = []
        window, cover = self.Lab[canvas], self.coverage[canvas]
        beneath, beneath_cover = self.beneath[canvas], self.beneath_coverage[canvas]
        for region in self._regions(uv, query, smudge, canvas, (x0, y0)):
            # The tool's pixels are its own (at opacity 1), however light its touch.
            lift = region.taken >= MIN_COVERAGE
            taken = region.taken[lift] * opacity
            window[lift] += taken[:, None] * (beneath[lift] - window[lift])
            cover[lift] = beneath_cover[lift] + (1.0 - taken) * (cover[lift] - beneath_cover[lift])
            on = region.alpha >= MIN_COVERAGE
            alpha = region.alpha * opacity
            beneath[on], beneath_cover[on] = window[on], cover[on]
            window[on] += alpha[on][:, None] * (region.colour[on] - window[on])
            np.maximum(cover, alpha, out=cover)
            used.append(region.exemplar)
        return used

    def srgb8(self, window: tuple[int, int, int, int] | None = None) -> np.ndarray:
        """The canvas, or its ``(x0, y0, x1, y1)`` window, as 8-bit sRGB."""
        Lab = self.Lab if window is None else self.Lab[window[1] : window[3], window[0] : window[2]]
        return np.round(Lab_to_srgb(Lab) * 255).astype(np.uint8)

    def save(self, path) -> None:
        """Write the canvas as a PNG."""
        write_png(path, self.srgb8())
