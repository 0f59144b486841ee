"""``python -m pipeline studio``: paint in the browser with the released libraries."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

HELP = "the painting studio (paint in the browser with the released libraries)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--libraries", type=Path, default=Path("processed/libraries"))
    parser.add_argument("--paintings", type=Path, default=Path("processed/paintings"))
    parser.add_argument(
        "--study", type=Path, default=Path("processed/study"), help="where study answers go"
    )
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=8770)
    parser.add_argument("--token", help="required off loopback (or PIPELINE_UI_TOKEN)")


def main(args: argparse.Namespace) -> int:
    from pipeline.studio.server import serve

    token = args.token or os.environ.get("PIPELINE_UI_TOKEN")
    return serve(args.paintings, args.libraries, args.host, args.port, token, args.study)
