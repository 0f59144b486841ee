"""Pictures for the capture protocol pages, made with the capture simulator.

``python -m pipeline protocols --out capture_protocols`` writes the printable sheets (every
paper × layout, PDF + PNG) and ``img/``: small views of each sheet and of a simulated
photo of a filled single-stroke sheet per medium, as a phone or DSLR would see it.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import cv2
import numpy as np
import rawpy

from pipeline.capture.printing import write_sheet
from pipeline.capture.sheet import LAYOUTS, PAPERS_MM, render_print, sheet_layout
from pipeline.contact_sheet import thumbnail
from pipeline.png import write_png
from pipeline.simulate.capture import simulate_capture
from pipeline.simulate.media import MEDIA

PICTURE_PX = 640


def write_protocols(out_dir: Path) -> list[Path]:
    """Write sheets and protocol pictures into ``out_dir``; return the files written."""
    out_dir = Path(out_dir)
    written: list[Path] = []
    for paper in PAPERS_MM:
        for layout in LAYOUTS:
            written += write_sheet(paper, layout, out_dir)
    for layout in LAYOUTS:
        grey = render_print(sheet_layout("a4", layout), 4.0)
        path = out_dir / "img" / f"layout_{layout}.png"
        write_png(path, thumbnail(grey, PICTURE_PX))
        written.append(path)
    with tempfile.TemporaryDirectory() as tmp:
        for k, medium in enumerate(MEDIA):
            dng = simulate_capture(Path(tmp), medium=medium, seed=900 + k, tilt_max_deg=20)
            with rawpy.imread(str(dng)) as raw:
                rgb = raw.postprocess(use_camera_wb=True)
            path = out_dir / "img" / f"photo_{medium}.png"
            write_png(path, thumbnail(np.ascontiguousarray(rgb), PICTURE_PX))
            written.append(path)
            crop = rgb[rgb.shape[0] // 3 : rgb.shape[0] // 3 + 700, 500:1500]
            path = out_dir / "img" / f"detail_{medium}.png"
            write_png(
                path,
                cv2.resize(np.ascontiguousarray(crop), (500, 350), interpolation=cv2.INTER_AREA),
            )
            written.append(path)
    return written
