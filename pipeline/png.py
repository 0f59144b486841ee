"""The PNG encoder of the whole pipeline, runtime included: numpy and zlib alone.

Deterministic by construction (no timestamp, no text chunk, one filter, one zlib level), so
a release's pictures are the same bytes on every machine whatever image libraries it has.
Grey, grey + alpha, RGB and RGBA, 8 or 16 bits per channel; every row is "Up"-filtered
(the difference to the row above), which costs one vectorised subtraction.

>>> data = png_bytes(np.zeros((2, 3, 3), np.uint8))
>>> data[:8] == b"\\x89PNG\\r\\n\\x1a\\n", data[12:16]
(True, b'IHDR')
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np

from pipeline.atomic import atomic_path

COMPRESSION_LEVEL = 3
"""zlib level: level 6 takes about twice the time for files under 10 % smaller."""

COLOUR_TYPES = {1: 0, 2: 4, 3: 2, 4: 6}
"""Channels → PNG colour type (grey, grey + alpha, RGB, RGBA)."""

UP_FILTER = 2


def _chunk(kind: bytes, data: bytes) -> bytes:
    crc = zlib.crc32(kind + data)
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)


def png_bytes(image: np.ndarray, level: int = COMPRESSION_LEVEL) -> bytes:
    """An ``(H, W)`` or ``(H, W, C)`` uint8 or uint16 array (C = 1…4, RGB order) as PNG."""
    image = np.asarray(image)
    if image.ndim == 2:
        image = image[..., None]
    if image.ndim != 3 or image.shape[2] not in COLOUR_TYPES or 0 in image.shape:
        raise ValueError(f"a PNG is (H, W) or (H, W, 1-4) pixels, not {image.shape}")
    if image.dtype not in (np.uint8, np.uint16):
        raise ValueError(f"a PNG holds uint8 or uint16 pixels, not {image.dtype}")
    h, w, c = image.shape
    depth = 8 * image.dtype.itemsize
    rows = np.ascontiguousarray(image, dtype=image.dtype.newbyteorder(">")).view(np.uint8)
    rows = rows.reshape(h, w * c * image.dtype.itemsize)
    filtered = np.empty((h, rows.shape[1] + 1), np.uint8)
    filtered[:, 0] = UP_FILTER
    filtered[0, 1:] = rows[0]
    np.subtract(rows[1:], rows[:-1], out=filtered[1:, 1:])  # modulo 256, as PNG wants
    header = struct.pack(">IIBBBBB", w, h, depth, COLOUR_TYPES[c], 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + _chunk(b"IHDR", header)
        + _chunk(b"IDAT", zlib.compress(filtered.tobytes(), level))
        + _chunk(b"IEND", b"")
    )


def write_png(path: Path, image: np.ndarray) -> None:
    """Write :func:`png_bytes` of ``image`` to ``path`` atomically."""
    data = png_bytes(image)
    with atomic_path(Path(path)) as tmp:
        tmp.write_bytes(data)
