"""``python -m pipeline bench NAME``: a stage's benchmark against its baseline, same run."""

from __future__ import annotations

import argparse
import importlib

from pipeline.bench import BENCHMARKS

HELP = "benchmark a stage against a baseline in the same run"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("stage", choices=BENCHMARKS)
    parser.add_argument(
        "--repeats", type=int, help="timed runs per measurement (default: the benchmark's own)"
    )


def main(args: argparse.Namespace) -> int:
    bench = importlib.import_module(f"pipeline.bench.{args.stage}")
    return bench.run() if args.repeats is None else bench.run(repeats=args.repeats)
