"""``python -m pipeline library add``: a library built from a session (``params.yaml``)."""

from __future__ import annotations

import argparse

HELP = "add a library built from a session (params.yaml)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("action", choices=["add"])
    parser.add_argument("name", help="library name (letters, digits, _)")
    parser.add_argument("--session", required=True)
    parser.add_argument("--captures", default="", help="file-name prefix of its captures")
    parser.add_argument("--kind", choices=["shape", "decorative"], default="shape")
    parser.add_argument("--matte", choices=["opaque", "glaze"], default="opaque")
    parser.add_argument("--version", default="0.1.0")
    parser.add_argument("--sdf", action="store_true", help="signed distance field (§4.4.1)")


def main(args: argparse.Namespace) -> int:
    from pipeline.session import INK_PATTERN_VALUES, add_library

    entry = {
        "session": args.session,
        "captures": args.captures,
        "matte": args.matte,
        "kind": args.kind,
        "version": args.version,
        "sdf": args.sdf,
        **(INK_PATTERN_VALUES if args.kind == "decorative" else {}),
    }
    add_library(args.name, entry)
    print(f"added library {args.name} (params.yaml: libraries.{args.name})")
    print(f"next: dvc repro release@{args.name}")
    return 0
