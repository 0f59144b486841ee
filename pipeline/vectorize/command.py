"""``python -m pipeline vectorize``: spines, outlines, ribs and uv per exemplar
(docs/stages/vectorize.md)."""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "spines, outlines, ribs and uv per exemplar"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("mask_dir", help="output folder of the mask stage")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument(
        "--annotations", type=Path, help="raw/annotations/<library>: annotations override"
    )
    parser.add_argument("--library", help="a params.yaml library whose own vectorize: values apply")


def main(args: argparse.Namespace) -> int:
    from pipeline.params import library_params
    from pipeline.vectorize.stage import run_vectorize

    return run_vectorize(
        Path(args.mask_dir),
        Path(args.out),
        library_params("vectorize", args.library),
        args.annotations,
    )
