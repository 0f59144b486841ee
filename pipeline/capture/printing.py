"""Write the printable capture sheet: a PDF at true paper size and a 300-dpi PNG."""

from __future__ import annotations

import io
from pathlib import Path

from PIL import Image

from pipeline.atomic import write_bytes_atomic
from pipeline.capture.sheet import render_print, sheet_layout
from pipeline.png import write_png

PRINT_DPI = 300.0


def write_sheet(paper: str, layout: str, out_dir: Path) -> tuple[Path, Path]:
    """Write ``sheet_<paper>_<layout>.pdf`` and ``.png`` into ``out_dir``.

    The PDF page is the paper's exact size (print at 100 %, "actual size"); the bytes are
    deterministic (no creation date).
    """
    sheet = sheet_layout(paper, layout)
    grey = render_print(sheet, PRINT_DPI / 25.4)
    stem = f"sheet_{paper}_{layout}"
    png_path, pdf_path = Path(out_dir) / f"{stem}.png", Path(out_dir) / f"{stem}.pdf"
    write_png(png_path, grey)
    buffer = io.BytesIO()
    Image.fromarray(grey, mode="L").save(
        buffer,
        format="PDF",
        resolution=PRINT_DPI,
        title=f"Capture sheet {paper} {layout}",
        creationDate=None,
        modDate=None,
    )
    write_bytes_atomic(pdf_path, buffer.getvalue())
    return pdf_path, png_path
