"""The resolution of a scan from the scale bars printed on its sheet (docs/stages/decode.md).

A scan's dpi tag is lost when the file is re-encoded, and kept when it is resized (then it
lies). The scan sheets carry 2-inch scale bars: solid dark rectangles, about 32 times as
long as they are thick, away from the grid's thin lines and the blobs of paint. A bar is a
dark connected region whose minimum-area rectangle is 15 to 60 times as long as thick, at
least 4 px thick and at least 60 % filled; its length over the bar's printed length is the
scan's px/mm, at any rotation. Where several bars are found, those within 3 % of the
longest are averaged.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

ASPECT = (15.0, 60.0)
"""Length over thickness of a bar's rectangle (the real sheets' bars: 32)."""
MIN_THICKNESS_PX = 4.0
MIN_FILL = 0.6
"""Share of its minimum-area rectangle a bar's region covers (a thin line's fragment or a
stroke's bristle streak covers far less at the same length)."""
DARK = 0.45
"""A pixel is dark below this share of the paper's level."""
AGREE = 0.03
"""Bars within this relative length of the longest one are the same printed length."""


@dataclass(frozen=True)
class ScaleBars:
    """The bars found: each one's corners (x, y) px, and their mean length."""

    corners: tuple[np.ndarray, ...]
    length_px: float

    def px_per_mm(self, bar_mm: float) -> float:
        return self.length_px / bar_mm


def find_scale_bars(rgb: np.ndarray) -> ScaleBars | None:
    """The scale bars of a scan (linear RGB, any range), or None when there is none.

    >>> image = np.ones((400, 600, 3), np.float32)
    >>> image[50:60, 100:420] = 0.05  # a 320 × 10 px bar
    >>> image[200:300, 150:350] = 0.1  # a blob of paint
    >>> bars = find_scale_bars(image)
    >>> round(bars.length_px), len(bars.corners)
    (320, 1)
    """
    grey = np.asarray(rgb, np.float32).mean(axis=2)
    paper = float(np.percentile(grey[::4, ::4], 95))
    if paper <= 0:
        return None
    dark = (grey < DARK * paper).astype(np.uint8)
    contours, _ = cv2.findContours(dark, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    found = []
    for contour in contours:
        if len(contour) < 4:
            continue
        (_, (w, h), _) = rect = cv2.minAreaRect(contour)
        long, thick = max(w, h), min(w, h)
        # The pixels on the contour itself count: a rectangle of pixel centres is one
        # px shorter each way than the region.
        long, thick = long + 1.0, thick + 1.0
        if thick < MIN_THICKNESS_PX or not ASPECT[0] <= long / thick <= ASPECT[1]:
            continue
        if (
            cv2.contourArea(contour) + 0.5 * cv2.arcLength(contour, True)
        ) < MIN_FILL * long * thick:
            continue
        found.append((long, cv2.boxPoints(rect)))
    if not found:
        return None
    longest = max(length for length, _ in found)
    same = [(length, box) for length, box in found if length >= (1 - AGREE) * longest]
    return ScaleBars(tuple(box for _, box in same), float(np.mean([length for length, _ in same])))
