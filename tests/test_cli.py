"""The command registry: every command and benchmark it names exists and is complete."""

from __future__ import annotations

import importlib

import pytest

from pipeline.bench import BENCHMARKS
from pipeline.cli import COMMANDS, build_parser, main


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_every_command_module_has_its_interface(name):
    module = importlib.import_module(COMMANDS[name])
    assert isinstance(module.HELP, str) and module.HELP
    assert callable(module.add_arguments) and callable(module.main)


@pytest.mark.parametrize("name", BENCHMARKS)
def test_every_benchmark_is_a_module_with_run(name):
    assert callable(importlib.import_module(f"pipeline.bench.{name}").run)


def test_a_command_parses_with_its_module_alone(capsys):
    """``python -m pipeline NAME`` builds the parser of NAME only; ``--help`` lists all."""
    args = build_parser(["mask"]).parse_args(["mask", "a.exr", "--out", "o"])
    assert args.command == "mask" and args.func.__module__ == COMMANDS["mask"]
    with pytest.raises(SystemExit):
        main(["--help"])
    listed = capsys.readouterr().out
    assert all(name in listed for name in COMMANDS if name != "demo-summary")
    assert "demo-summary" not in listed
