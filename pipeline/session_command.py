"""``python -m pipeline session add``: a capture session in ``raw/NAME`` and ``params.yaml``."""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "add a capture session (raw/NAME, params.yaml)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("action", choices=["add"])
    parser.add_argument("name", help="session name (letters, digits, _)")
    parser.add_argument("sources", nargs="+", help="capture files or folders to copy in")
    parser.add_argument("--capture", choices=["sheet", "scan"], default="sheet")
    parser.add_argument("--scan-dpi", type=float, help="a scan's dpi, where its files declare none")


def main(args: argparse.Namespace) -> int:
    from pipeline.session import add_session

    folder = add_session(
        args.name, [Path(s) for s in args.sources], args.capture, scan_dpi=args.scan_dpi
    )
    print(f"added session {args.name}: {len(list(folder.iterdir()))} captures in {folder}")
    print("next: pipeline library add NAME --session " + args.name + " --kind shape")
    return 0
