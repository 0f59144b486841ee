"""Benchmarks (docs/benchmarks.md): medians and a ratio to a baseline run alongside.

One module per benchmark, each with ``run(repeats) -> int``; ``python -m pipeline bench
NAME`` runs :data:`BENCHMARKS`' module ``NAME``.
"""

BENCHMARKS = (
    "annotation",
    "charts",
    "deco",
    "decode",
    "interactions",
    "library",
    "mask",
    "pen",
    "runtime",
    "scale",
    "studio",
    "vectorize",
)
"""The benchmarks there are: each a module ``pipeline.bench.<name>``."""
