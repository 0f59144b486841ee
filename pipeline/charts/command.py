"""``python -m pipeline charts``: colour-compositing chart cells → ``chart.json``
(docs/stages/charts.md)."""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "colour-compositing chart cells → chart.json (CIELAB)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    p = parser
    p.add_argument("inputs", nargs="+", type=Path, help="decoded .exr files or folders")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--n", type=int, help="base paints (grid N+1 × N+1); default: detected")
    p.add_argument(
        "--params",
        action="store_true",
        help="take --n, --paints, --primaries from params.yaml: charts.*",
    )
    p.add_argument("--grid", choices=["auto", "sheet", "detect", "colorchecker"], default="auto")
    p.add_argument(
        "--paints",
        type=Path,
        help="K/S table (CSV) of the paints the chart is mixed from: corrects the colours "
        "for them (the camera's sensitivities must be known)",
    )
    p.add_argument(
        "--primaries",
        help="comma-separated names in --paints that were mixed (default: the five of §5.4)",
    )


def main(args: argparse.Namespace) -> int:
    from pipeline.charts.stage import run_charts
    from pipeline.inputs import expand_inputs

    inputs = expand_inputs(args.inputs, ".exr")
    if args.params:
        from pipeline.params import load_params

        params = load_params("charts")
        args.n, args.paints, names = int(params["n"]), Path(params["paints"]), params["primaries"]
    else:
        names = args.primaries.split(",") if args.primaries else None
    paints = None
    if args.paints is not None:
        from pipeline.pigment.paints import PRIMARIES, read_paints, select_paints

        paints = select_paints(read_paints(args.paints), names or PRIMARIES, args.paints)
    return run_charts(inputs, args.out, args.grid, args.n, paints)
