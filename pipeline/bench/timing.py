"""What every benchmark shares: timing, and the 512 × 512 exemplar several of them use."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from pathlib import Path


def median_seconds(
    work: Callable[..., object], repeats: int, setup: Callable[[], object] | None = None
) -> float:
    """Median seconds of ``work()``, or of ``work(setup())`` with ``setup`` untimed."""
    times = []
    for _ in range(repeats):
        args = () if setup is None else (setup(),)
        start = time.perf_counter()
        work(*args)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def bench_exemplar(seed: int = 5):
    """A 512 × 512 exemplar at 10 px/mm: a wide dry-brush stroke, lightness and mask."""
    import numpy as np

    from pipeline.simulate.media import MEDIA, render_stroke
    from pipeline.simulate.strokes import random_stroke

    cell = (0.0, 0.0, 51.2, 51.2)
    geometry = random_stroke(np.random.default_rng(seed), cell, (7.0, 9.0))
    raster = render_stroke(geometry, MEDIA["dry_brush"], seed, 10.0, cell)
    lightness_L = 100.0 - 80.0 * raster.coverage
    return lightness_L, raster.coverage, raster.paint_region(10.0), geometry


def bench_masks(root: Path, count: int) -> list[str]:
    """``count`` 512 × 512 exemplars of :func:`bench_exemplar` as a mask folder's library,
    written by the mask stage's own writer."""
    import numpy as np

    from pipeline.masking.stage import MaskedExemplar, write_exemplar

    ids = []
    for k in range(count):
        lightness_L, alpha, mask, _ = bench_exemplar(seed=5 + k)
        exemplar = MaskedExemplar(
            f"e{k:02d}",
            rgb=np.full((*mask.shape, 3), 0.05, np.float32),
            alpha=alpha,
            lightness_L=lightness_L,
            mask=mask,
            record={"size_px": list(mask.shape[::-1])},
        )
        (root / "bench").mkdir(parents=True, exist_ok=True)
        ids.append(write_exemplar(root / "bench", exemplar).name)
    return ids
