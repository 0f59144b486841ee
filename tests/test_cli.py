"""The command line's lists that must follow the code they front."""

from __future__ import annotations


def test_bench_stages_are_the_benchmarks():
    """``bench``'s choices (kept in the CLI so it starts without importing the benchmarks)
    name exactly the benchmarks there are."""
    from pipeline.bench import BENCHMARKS
    from pipeline.cli import BENCH_STAGES

    assert sorted(BENCH_STAGES) == sorted(BENCHMARKS)
