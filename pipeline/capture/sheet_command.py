"""``python -m pipeline sheet``: the printable capture sheet (PDF + 300-dpi PNG)."""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.capture.sheet import LAYOUTS, PAPERS_MM

HELP = "write the printable capture sheet (PDF + 300-dpi PNG)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--paper", choices=list(PAPERS_MM), default="a4")
    parser.add_argument("--layout", choices=list(LAYOUTS), default="shapes")
    parser.add_argument("--out", type=Path, default=Path("capture_protocols"))


def main(args: argparse.Namespace) -> int:
    from pipeline.capture.printing import write_sheet

    pdf, png = write_sheet(args.paper, args.layout, args.out)
    print(f"wrote {pdf} and {png} — print at 100 % (actual size)")
    return 0
