"""``python -m pipeline interactions``: smear pairs (docs/stages/interactions.md)."""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "smear pairs: F, B, Ω, Ψ, polylines, operator"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("inputs", nargs="+", type=Path, help="decoded .exr files or folders")
    parser.add_argument("--out", type=Path, required=True)


def main(args: argparse.Namespace) -> int:
    from pipeline.inputs import expand_inputs
    from pipeline.interactions.stage import run_interactions
    from pipeline.params import load_params

    inputs = expand_inputs(args.inputs, ".exr")
    inset = float(load_params("mask")["cell_inset_mm"])
    return run_interactions(inputs, args.out, load_params("vectorize"), inset)
