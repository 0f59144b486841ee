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
    for manifest in sorted(Path("processed/libraries").glob("*/*/library.json")):
        record = json.loads(manifest.read_text())
        print(
            f"released library {record['name']} {record['version']} ({record['kind']}, "
            f"{len(record['exemplars'])} exemplars): {manifest.parent.resolve()}"
        )
        if "preview_strokes.png" in record["files"]:
            print(f"  what it paints: {(manifest.parent / 'preview_strokes.png').resolve()}")
    return 0
