"""The pen stage: a folder of recordings → ``strokes.npz`` and ``strokes.json`` (§2.3).

``processed/pen/<name>/`` appears whole or not at all; a recording that does not parse
stops the stage with one error naming it (a library is never built from part of a page
set).
"""

from __future__ import annotations

import json
from pathlib import Path

from pipeline.atomic import atomic_dir, dumps_json, npz_bytes, write_bytes_atomic
from pipeline.errors import InputError
from pipeline.formats.pen import Recording, parse_recording
from pipeline.hashing import sha256_bytes
from pipeline.pen.strokes import ATTRIBUTES, library_strokes


def read_recordings(folder: Path) -> tuple[list[Recording], list[dict]]:
    """The recordings of ``folder`` (``*.json``, by name) and their sources (sha256).

    Raises
    ------
    InputError
        No such folder, no recording in it, or one that does not parse.
    """
    if not folder.is_dir():
        raise InputError(folder, "no such folder of pen recordings", "record or import pages first")
    files = sorted(folder.glob("*.json"))
    if not files:
        raise InputError(
            folder,
            "holds no recordings (*.json)",
            "draw pages on the annotation server's /pen page or run pipeline pen import",
        )
    recordings, sources = [], []
    for file in files:
        data = file.read_bytes()
        try:
            obj = json.loads(data)
        except (ValueError, RecursionError) as exc:
            raise InputError(file, f"not JSON ({exc})", "fix or remove the file") from None
        recordings.append(parse_recording(obj, str(file)))
        sources.append({"file": file.name, "sha256": sha256_bytes(data)})
    return recordings, sources


def run_pen_stage(folder: Path, out: Path, params: dict) -> dict:
    """Build the strokes of one pen library; return the summary written beside them."""
    recordings, sources = read_recordings(folder)
    try:
        strokes = library_strokes(
            recordings,
            float(params["spacing_px"]),
            int(params["min_samples"]),
            tuple(params.get("positional") or ()),
        )
    except ValueError as exc:
        raise InputError(folder, str(exc), "record pages with a pen (pressure and tilt)") from None
    summary = {
        "artists": sorted({r.artist for r in recordings}),
        "sources": sources,
        "strokes": len(strokes.offsets) - 1,
        "samples": len(strokes.positions),
        "spacing_px": strokes.spacing,
        "attributes": list(ATTRIBUTES),
        "skipped": strokes.skipped,
        "positional": strokes.positional,
    }
    with atomic_dir(out) as tmp:
        write_bytes_atomic(tmp / "strokes.npz", npz_bytes(strokes.arrays()))
        write_bytes_atomic(tmp / "strokes.json", dumps_json(summary).encode())
    return summary
