"""``python -m pipeline protocols``: the capture protocol pages, with pictures."""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "write the capture protocol pages with pictures"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("capture_protocols"))


def main(args: argparse.Namespace) -> int:
    from pipeline.simulate.protocols import write_protocols

    for path in write_protocols(args.out):
        print(f"wrote {path}")
    return 0
