"""``python -m pipeline serve``: the annotation web UI (docs/annotation.md)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

HELP = "the annotation web UI (FastAPI, loopback by default)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--annotations", type=Path, default=Path("raw/annotations"))
    parser.add_argument("--masks", type=Path, default=Path("processed/mask"))
    parser.add_argument(
        "--pen", type=Path, default=Path("raw/pen"), help="where the /pen page saves recordings"
    )
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=8765)
    parser.add_argument("--token", help="required off loopback (or PIPELINE_UI_TOKEN)")


def vectorize_values(library: str) -> dict:
    """A library's vectorize values from params.yaml, as its vectorize stage uses them; the
    section's own for a mask folder params.yaml names no library for."""
    from pipeline.params import library_params, load_params

    named = library in (load_params("libraries") or {})
    return library_params("vectorize", library if named else None)


def main(args: argparse.Namespace) -> int:
    from pipeline.annotation.server import serve

    token = args.token or os.environ.get("PIPELINE_UI_TOKEN")
    return serve(
        args.masks,
        args.annotations,
        vectorize_values,
        args.host,
        args.port,
        token,
        args.pen,
    )
