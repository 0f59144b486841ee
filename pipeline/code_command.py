"""``python -m pipeline code --out processed/code COMMAND...``: the source files each command
runs, with their hashes (:mod:`pipeline.code_fingerprint`), one JSON per command."""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "record the source files each stage's command runs (stage code of dvc.yaml)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("commands", nargs="+", metavar="COMMAND", help="commands the stages run")
    parser.add_argument("--out", type=Path, required=True, help="folder of COMMAND.json files")


def main(args: argparse.Namespace) -> int:
    from pipeline.atomic import atomic_dir, write_json_atomic
    from pipeline.cli import COMMANDS
    from pipeline.code_fingerprint import fingerprint
    from pipeline.errors import InputError

    unknown = [c for c in args.commands if c not in COMMANDS]
    if unknown:
        raise InputError(
            "dvc.yaml", f"no command {unknown[0]}", f"choose among {', '.join(COMMANDS)}"
        )
    with atomic_dir(args.out) as folder:
        for command in sorted(set(args.commands)):
            write_json_atomic(folder / f"{command}.json", fingerprint(command))
    print(f"code of {len(set(args.commands))} commands recorded in {args.out}")
    return 0
