"""``python -m pipeline smudges``: smudge pairs, registered before/after
(docs/stages/interactions.md)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = "smudge pairs: register before/after, smudging operator"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "inputs",
        nargs="+",
        type=Path,
        help="BEFORE AFTER raw photos, *-before.dng photos (each with its -after.dng), or a folder",
    )
    parser.add_argument("--decoded", type=Path, required=True, help="where the photos were decoded")
    parser.add_argument("--out", type=Path, required=True)


def photo_pairs(inputs: list[Path]) -> list[tuple[Path, Path]] | None:
    """(before, after) photos: a folder's or the named ``*-before.dng`` with their
    ``-after.dng``, else the arguments taken two by two (``None`` if their count is odd)."""
    from pipeline.inputs import expand_inputs

    befores = None
    if len(inputs) == 1 and inputs[0].is_dir():
        befores = expand_inputs(inputs, "-before.dng")
    elif all(p.name.endswith("-before.dng") for p in inputs):
        befores = inputs
    if befores is not None:
        return [(b, b.with_name(b.name.replace("-before.dng", "-after.dng"))) for b in befores]
    if len(inputs) % 2 == 0:
        return list(zip(inputs[::2], inputs[1::2], strict=True))
    return None


def main(args: argparse.Namespace) -> int:
    from pipeline.interactions.smudge import run_smudges
    from pipeline.params import load_params

    pairs = photo_pairs(args.inputs)
    if pairs is None:
        print(
            "error: give BEFORE AFTER pairs of photos, or one folder of *-before/-after",
            file=sys.stderr,
        )
        return 2
    params = {
        **load_params("vectorize"),
        **load_params("interactions"),
        "px_per_mm": float(load_params("decode")["px_per_mm"]),
        "cell_inset_mm": float(load_params("mask")["cell_inset_mm"]),
    }
    return run_smudges(pairs, args.decoded, args.out, params)
