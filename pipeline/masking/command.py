"""``python -m pipeline mask``: alpha mattes and masks, one folder per exemplar
(docs/stages/mask.md)."""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "alpha mattes and masks, one folder per exemplar"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("inputs", nargs="+", help="decoded captures (.exr) or folders of them")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument(
        "--matte",
        choices=["opaque", "glaze"],
        default="opaque",
        help="opaque paint or charcoal (default), or a transparent glaze (watercolour)",
    )
    parser.add_argument("--px-per-mm", type=float, help="resolution of captures that declare none")
    parser.add_argument(
        "--library", help="a params.yaml library whose own mask: values apply (e.g. thin lines)"
    )


def main(args: argparse.Namespace) -> int:
    from pipeline.inputs import expand_inputs
    from pipeline.masking.stage import run_mask
    from pipeline.params import library_params

    return run_mask(
        expand_inputs(args.inputs, ".exr"),
        Path(args.out),
        library_params("mask", args.library),
        matte=args.matte,
        px_per_mm=args.px_per_mm,
    )
