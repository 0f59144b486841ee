"""``python -m pipeline precompute``: SDF, pyramids, orientation, neighbourhoods, features
(§4.4; docs/stages/release.md)."""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "SDF, pyramids, orientation, neighbourhoods, features"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("mask_dir")
    parser.add_argument("vector_dir")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument(
        "--sdf", action="store_true", help="also the signed distance field (§4.4.1)"
    )
    parser.add_argument(
        "--library", help="take the SDF switch from params.yaml: libraries.NAME.sdf"
    )


def main(args: argparse.Namespace) -> int:
    from pipeline.params import load_params
    from pipeline.precompute.stage import run_precompute

    library = load_params("libraries").get(args.library, {}) if args.library else {}
    return run_precompute(
        Path(args.mask_dir),
        Path(args.vector_dir),
        Path(args.out),
        load_params("precompute"),
        sdf=args.sdf or bool(library.get("sdf", False)),
    )
