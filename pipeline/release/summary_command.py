"""``python -m pipeline demo-summary``: where ``./run demo`` put each output."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

HELP = "list the demo's outputs: sessions, contact sheets, released libraries"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """No options: it reads the working tree's ``raw/`` and ``processed/``."""


def main(args: argparse.Namespace) -> int:
    print("\n== demo outputs")
    print(f"sample session (simulated DNGs + truth): {Path('raw/sample').resolve()}")
    for decoded in sorted(p for p in Path("processed/decode").iterdir() if p.is_dir()):
        for exr in sorted(decoded.glob("*.exr")):
            print(f"decoded: {exr}  (preview {exr.with_suffix('.preview.png')})")
        print(
            f"contact sheet of session {decoded.name}: {(decoded / 'contact_sheet.png').resolve()}"
        )
    for stage in ("mask", "vectorize", "interactions", "smudges"):
        for sheet in sorted(Path("processed", stage).glob("*/contact_sheet.png")):
            count = len(list(sheet.parent.glob("*/")))
            print(
                f"{stage} {sheet.parent.name}: {count} exemplars, contact sheet {sheet.resolve()}"
            )
    if Path("raw/sample_pen").is_dir():
        print(f"sample pen recordings (simulated artists): {Path('raw/sample_pen').resolve()}")
    for manifest in sorted(Path("processed/libraries").glob("*/*/library.json")):
        record = json.loads(manifest.read_text())
        held = (
            f"{record['pen']['stroke_count']} pen strokes"
            if record["kind"] == "pen"
            else f"{len(record['exemplars'])} exemplars"
        )
        print(
            f"released library {record['name']} {record['version']} ({record['kind']}, "
            f"{held}): {manifest.parent.resolve()}"
        )
        for picture in ("preview_strokes.png", "pictures/preview.png"):
            if picture in record["files"]:
                print(f"  what it paints: {(manifest.parent / picture).resolve()}")
    return 0
