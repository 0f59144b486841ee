"""``python -m pipeline simulate``: one photographed capture sheet (DNG + truth)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pipeline.capture.sheet import PAPERS_MM

HELP = "simulate one photographed capture sheet (DNG + truth)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    p = parser
    p.add_argument("--kind", default="shape")
    p.add_argument("--medium", default="dry_brush")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--illuminant",
        default="D65",
        help="colour-science illuminant (D65, A, FL2, FL11...) or 'Planckian T K' (a black body)",
    )
    p.add_argument(
        "--camera",
        default="Nikon 5100 (NPL)",
        help="a name in colour.MSDS_CAMERA_SENSITIVITIES, or 'CIE 1931 colorimeter' (an "
        "ideal colorimetric camera); unique prefix accepted",
    )
    p.add_argument("--paper", choices=list(PAPERS_MM), default="a4")
    p.add_argument("--paper-colour", default="bright", help="the sheet's paper: bright, cream")
    p.add_argument("--tilt-max", type=float, default=25.0, help="largest camera tilt, degrees")
    p.add_argument("--no-colorchecker", action="store_true")
    p.add_argument("--truth-px-per-mm", type=float, default=10.0)
    p.add_argument(
        "--paints", help="chart: measured K/S of the paints (default: the shipped Golden table)"
    )
    p.add_argument("--chart-n", type=int, default=8, help="chart: base paints")
    p.add_argument("--chart-thickness", choices=["thin", "thick"], default="thin")
    p.add_argument("--chart-seed", type=int, default=1, help="chart: seeds the paint mixtures")
    p.add_argument("--glare-cell", help="chart: ROW,COL of a cell to clip with glare")
    p.add_argument("--glare-sigma", type=float, default=1.2, help="chart: glare size, mm")
    p.add_argument("--missing-cells", help="chart: ROW,COL;ROW,COL of cells left unpainted")
    p.add_argument("--smear-paints", default="red,blue", help="smear: FOREGROUND,BACKGROUND")
    p.add_argument("--smudge-state", choices=["before", "after"], default="before")
    p.add_argument("--pose-seed", type=int, help="another camera pose for the same sheet")
    p.add_argument("--exposure", type=float, default=0.85, help="share of the sensor's range")
    p.add_argument(
        "--pairs", type=int, help="smear / smudge: paint only the first N cells (default all)"
    )
    p.add_argument("--style", default="vine", help="decorative: the design (vine, scroll, chain)")
    p.add_argument("--cells", type=int, help="decorative: paint only the first N cells")
    p.add_argument("--out", type=Path, required=True)


def _chart_request(args: argparse.Namespace):
    """The chart to paint, from the ``--chart-*`` options (``None`` for other kinds)."""
    from pipeline.pigment.paints import read_paints
    from pipeline.simulate.capture import ChartRequest

    if args.kind != "chart":
        return None
    glare = tuple(int(v) for v in args.glare_cell.split(",")) if args.glare_cell else None
    missing = args.missing_cells.split(";") if args.missing_cells else []
    return ChartRequest(
        read_paints(args.paints),
        args.chart_n,
        args.chart_thickness,
        args.chart_seed,
        glare,
        args.glare_sigma,
        tuple(tuple(int(v) for v in cell.split(",")) for cell in missing),
    )


def main(args: argparse.Namespace) -> int:
    from pipeline.simulate.capture import simulate_capture

    chart = _chart_request(args)
    try:
        path = simulate_capture(
            args.out,
            kind=args.kind,
            medium=args.medium,
            seed=args.seed,
            illuminant=args.illuminant,
            camera=args.camera,
            paper=args.paper,
            tilt_max_deg=args.tilt_max,
            colorchecker=not args.no_colorchecker,
            truth_px_per_mm=args.truth_px_per_mm,
            chart=chart,
            smear_paints=tuple(args.smear_paints.split(",")),
            smudge_state=args.smudge_state,
            paper_colour=args.paper_colour,
            pose_seed=args.pose_seed,
            exposure=args.exposure,
            pairs_painted=args.pairs,
            style=args.style,
            cells=args.cells,
        )
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(path)
    return 0
