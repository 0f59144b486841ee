"""Contact sheets: the pictures that show a stage's quality (docs/architecture.md §0, pictures).

A grid of labelled thumbnails, each carrying the stage's overlays; deterministic bytes.
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np

from pipeline.png import write_png


def thumbnail(image: np.ndarray, size: int) -> np.ndarray:
    """Shrink an 8-bit RGB image so its longer side is ``size`` px (never enlarges)."""
    scale = min(1.0, size / max(image.shape[:2]))
    if scale == 1.0:
        return image
    return cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)


ASCII_FOR = {"Δ": "d", "×": "x", "≤": "<=", "≥": ">=", "–": "-", "—": "-", "°": " deg", "²": "^2"}
"""What a label's non-ASCII characters are drawn as: OpenCV's Hershey font has glyphs for
ASCII alone and draws every other character as ``?``."""


def ascii_label(line: str) -> str:
    """A label as the Hershey font can draw it.

    >>> ascii_label("km: training ΔE76 0.61, 3 × 3")
    'km: training dE76 0.61, 3 x 3'
    """
    return "".join(ASCII_FOR.get(c, c) if ord(c) > 127 else c for c in line)


def contact_sheet(
    tiles: list[tuple[np.ndarray, list[str]]], columns: int = 4, label_px: int = 18
) -> np.ndarray:
    """Lay out 8-bit RGB tiles in a grid with up to a few text lines under each.

    Parameters
    ----------
    tiles
        ``(image, lines)`` pairs; images may differ in size.
    columns
        Tiles per row.
    label_px
        Height of one text line.
    """
    columns = max(1, min(columns, len(tiles)))
    n_lines = max(len(lines) for _, lines in tiles)
    cell_w = max(t.shape[1] for t, _ in tiles) + 8
    cell_h = max(t.shape[0] for t, _ in tiles) + 8 + n_lines * label_px
    rows = -(-len(tiles) // columns)
    sheet = np.full((rows * cell_h, columns * cell_w, 3), 255, np.uint8)
    for k, (tile, lines) in enumerate(tiles):
        r, c = divmod(k, columns)
        y, x = r * cell_h + 4, c * cell_w + 4
        rgb = tile if tile.ndim == 3 else np.repeat(tile[..., None], 3, axis=2)
        sheet[y : y + rgb.shape[0], x : x + rgb.shape[1]] = rgb[..., :3]
        for j, line in enumerate(lines):
            cv2.putText(
                sheet,
                ascii_label(line),
                (x, y + rgb.shape[0] + (j + 1) * label_px - 4),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.45,
                (0, 0, 0),
                1,
                cv2.LINE_AA,
            )
    return sheet


def finish_stage(
    out_dir, tiles: list[tuple[np.ndarray, list[str]]], summary: str, failed: int, columns: int = 3
) -> int:
    """Write a stage's ``contact_sheet.png`` (when it made tiles), print its one-line summary
    (with the failures) to stderr, and return its exit status (2 when any input failed)."""
    if tiles:
        write_png(Path(out_dir) / "contact_sheet.png", contact_sheet(tiles, columns=columns))
    print(summary + (f"; {failed} failed" if failed else ""), file=sys.stderr)
    return 2 if failed else 0
