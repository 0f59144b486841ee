"""``python -m pipeline <command>``: the registry of commands.

Each command lives next to the code it runs, in a module exposing ``HELP`` (one line),
``add_arguments(parser)`` and ``main(args) -> int``. Running a command imports its module
alone, so a DVC stage depends on its own command module, not on every command's
(docs/architecture.md §1).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from types import ModuleType

from pipeline.errors import InputError

COMMANDS: dict[str, str] = {
    "sheet": "pipeline.capture.sheet_command",
    "protocols": "pipeline.simulate.protocols_command",
    "simulate": "pipeline.simulate.simulate_command",
    "sample": "pipeline.simulate.sample_command",
    "session": "pipeline.session_command",
    "library": "pipeline.library_command",
    "code": "pipeline.code_command",
    "decode": "pipeline.decode.command",
    "mask": "pipeline.masking.command",
    "vectorize": "pipeline.vectorize.command",
    "serve": "pipeline.annotation.command",
    "charts": "pipeline.charts.command",
    "pen": "pipeline.pen.command",
    "interactions": "pipeline.interactions.command",
    "smudges": "pipeline.interactions.smudge_command",
    "precompute": "pipeline.precompute.command",
    "release": "pipeline.release.command",
    "repro": "pipeline.repro_command",
    "render": "pipeline.runtime.command",
    "studio": "pipeline.studio.command",
    "study": "pipeline.studio.study_command",
    "eval": "pipeline.evaluation.command",
    "bench": "pipeline.bench.command",
    "fuzz": "pipeline.fuzz.command",
    "demo-summary": "pipeline.release.summary_command",
}
"""Command name → the module that implements it, in the order ``--help`` lists them."""

HIDDEN = {"demo-summary", "code"}
"""Commands ``./run demo`` or a DVC stage calls that a user has no reason to: runnable, not
listed."""


def command_module(name: str) -> ModuleType:
    """The module implementing command ``name`` (a key of :data:`COMMANDS`)."""
    return importlib.import_module(COMMANDS[name])


def build_parser(names: list[str] | None = None) -> argparse.ArgumentParser:
    """The argument parser of the commands ``names`` (default: all but :data:`HIDDEN`)."""
    parser = argparse.ArgumentParser(
        prog="python -m pipeline", description="Exemplar library pipeline for data-driven painting."
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in names or [n for n in COMMANDS if n not in HIDDEN]:
        module = command_module(name)
        command = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(command)
        command.set_defaults(func=module.main)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run a command; user errors print one ``error:`` line and exit 2."""
    argv = sys.argv[1:] if argv is None else list(argv)
    # Only the named command's module is imported; --help and typos get the full list.
    names = [argv[0]] if argv and argv[0] in COMMANDS else None
    args = build_parser(names).parse_args(argv)
    try:
        return int(args.func(args))
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
