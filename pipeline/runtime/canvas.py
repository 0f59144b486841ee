"""A canvas to paint synthesised strokes on, with pigment compositing (§3.6, §5.5).

The canvas holds CIELAB per pixel (starting as the paper) and the coverage painted so
far. ``paint(stroke)`` lays the stroke's solid colour over the canvas with its coverage
(plain alpha compositing), or, with a :class:`Pigment`, asks a pigment library's fitted
model (``alpha``, ``rbf`` or ``km``, §5.5) what the paint glazed over the canvas colour
looks like and lays that down with the stroke's coverage. With a smear library the stroke
drags the paint it crosses along (§3.7.5); ``smudge(stroke, library)`` smudges the paint
along a transparent tool's footprint (§3.7.6).
"""

from __future__ import annotations

import numpy as np

from pipeline.library.reader import Library
from pipeline.pigment.models import predict
from pipeline.runtime.brush import Stroke
from pipeline.runtime.colour import Lab_to_srgb, parse_colour
from pipeline.runtime.interaction import Interaction, length_over_width
from pipeline.runtime.png import write_png

MIN_COVERAGE = 0.01
"""Pixels a stroke covers less than this are left alone."""


class Pigment:
    """A pigment library's model, ready to composite (``method``: alpha, rbf or km)."""

    def __init__(self, library: Library, method: str = "km"):
        self.model = library.pigment_model(method)
        self.method = method

    def composite(self, fg: np.ndarray, bg: np.ndarray) -> np.ndarray:
        """CIELAB of paint ``fg`` (its colour on white) glazed over ``bg`` (``(m, 3)`` each)."""
        # Per-query refinement (Eq. 5.20-5.21) re-fits the model per distinct colour: far
        # too slow for every canvas pixel, so the canvas composites with the fitted model.
        options = {"refine": False} if self.method == "km" else {}
        return predict(self.model, fg, bg, **options)


class Canvas:
    """``height × width`` pixels of CIELAB, initially the paper colour."""

    def __init__(self, width: int, height: int, paper="#ffffff"):
        if int(width) < 1 or int(height) < 1:
            raise ValueError(f"a canvas needs a positive size, not {width}×{height}")
        self.Lab = np.broadcast_to(parse_colour(paper), (int(height), int(width), 3)).copy()
        self.coverage = np.zeros((int(height), int(width)), np.float32)

    @property
    def shape(self) -> tuple[int, int]:
        return self.coverage.shape

    def _window(self, stroke: Stroke) -> tuple[tuple[slice, slice], tuple[slice, slice]]:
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

    def _interaction(self, stroke: Stroke, interaction: Interaction, canvas, local):
        """The warped operator and carried colour over the window, and the exemplars used."""
        alpha, carried, used = interaction.alpha(
            stroke.coverage[local],
            stroke.uv[local],
            self.coverage[canvas],
            self.Lab[canvas],
            length_over_width(stroke.query.x, stroke.query.thickness),
        )
        return alpha, carried, [exemplar for _, exemplar in used]

    def paint(
        self, stroke: Stroke, pigment: Pigment | None = None, smear: Interaction | None = None
    ) -> list[str]:
        """Lay a stroke on the canvas (plain alpha compositing, or through ``pigment``).

        With a ``smear`` library, the paint already on the canvas that the stroke crosses
        is dragged into it (§3.7.5): ``C_p = α C_b + (1 − α) C_f`` with the warped smearing
        operator α. Returns the smear exemplars used, one per crossing.

        Raises
        ------
        ValueError
            A stroke entirely off the canvas.
        """
        canvas, local = self._window(stroke)
        cover = stroke.coverage[local]
        on = cover >= MIN_COVERAGE
        bg = self.Lab[canvas][on]
        fg = stroke.solid[local][on]
        used = []
        if smear is not None:
            alpha, carried, used = self._interaction(stroke, smear, canvas, local)
            share = alpha[on][:, None]
            fg = share * carried[on] + (1.0 - share) * fg
        top = fg if pigment is None else pigment.composite(fg, bg)
        region = self.Lab[canvas]
        region[on] = bg + cover[on][:, None] * (top - bg)
        self.coverage[canvas] = np.maximum(self.coverage[canvas], cover)
        return used

    def smudge(self, stroke: Stroke, smudge: Interaction) -> list[str]:
        """Smudge the canvas along a stroke's footprint: the tool is transparent (§3.7.6).

        Where the stroke crosses paint, the warped smudging operator (× the warped
        blending-attenuation mask) is the alpha with which the crossing's background colour
        C_b is laid down. Returns the smudge exemplars used, one per crossing.

        Raises
        ------
        ValueError
            A stroke entirely off the canvas.
        """
        canvas, local = self._window(stroke)
        alpha, carried, used = self._interaction(stroke, smudge, canvas, local)
        on = alpha >= MIN_COVERAGE
        region = self.Lab[canvas]
        region[on] += alpha[on][:, None] * (carried[on] - region[on])
        self.coverage[canvas] = np.maximum(self.coverage[canvas], alpha.astype(np.float32))
        return used

    def srgb8(self) -> np.ndarray:
        """The canvas as 8-bit sRGB."""
        return np.round(Lab_to_srgb(self.Lab) * 255).astype(np.uint8)

    def save(self, path) -> None:
        """Write the canvas as a PNG."""
        write_png(path, self.srgb8())
