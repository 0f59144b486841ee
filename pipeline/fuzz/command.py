"""``python -m pipeline fuzz TARGET --seconds N``: coverage-guided fuzzing with atheris."""

from __future__ import annotations

import argparse
import sys
import tempfile
import types
from pathlib import Path

from pipeline.errors import InputError
from pipeline.fuzz.targets import TARGETS

HELP = f"fuzz a reader ({', '.join(sorted(TARGETS))}) with atheris"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("target", choices=sorted(TARGETS))
    parser.add_argument("--seconds", type=int, default=60, help="how long to fuzz")
    parser.add_argument(
        "--corpus", type=Path, help="keep the inputs found here (default: a temporary folder)"
    )


def _instrument_pipeline(atheris) -> None:
    """Coverage feedback from every function of the pipeline's loaded modules (all of
    numpy, colour-science and OpenCV's Python would take minutes to instrument)."""
    for name, module in list(sys.modules.items()):
        if not name.startswith("pipeline.") or name.startswith("pipeline.fuzz"):
            continue
        for value in list(vars(module).values()):
            owned = getattr(value, "__module__", None) == name
            members = vars(value).values() if isinstance(value, type) and owned else [value]
            for member in members:
                if isinstance(member, types.FunctionType) and member.__module__ == name:
                    atheris.instrument_func(member)


def main(args: argparse.Namespace) -> int:
    try:
        import atheris
    except ImportError as exc:
        raise InputError(
            "atheris", "not installed", "pip install atheris (Linux, Python 3.11)"
        ) from exc
    target = TARGETS[args.target]
    corpus = args.corpus or Path(tempfile.mkdtemp(prefix=f"fuzz-{args.target}-"))
    corpus.mkdir(parents=True, exist_ok=True)
    for k, seed in enumerate(target.seeds()):
        (corpus / f"seed-{k}").write_bytes(seed)
    print(f"fuzzing {args.target} for {args.seconds} s; corpus {corpus}", flush=True)
    flags = [sys.argv[0], str(corpus), f"-max_total_time={args.seconds}", "-rss_limit_mb=4096"]
    flags += ["-timeout=30", "-print_final_stats=1", f"-artifact_prefix={corpus}/"]
    target.one_input(target.seeds()[0])  # imports the reader and all it uses
    _instrument_pipeline(atheris)
    atheris.Setup(flags, target.one_input)
    atheris.Fuzz()
    return 0
