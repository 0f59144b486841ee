"""Benchmarks (house rule 5): each prints medians and a ratio to a baseline run alongside.

``python -m pipeline bench decode``: our full decode of a 6.3 MP simulated DNG (read,
demosaic, markers, rectification, flat field, white balance, colour correction, EXR +
preview + JSON) against rawpy's plain ``postprocess()`` of the same file; then seconds per
capture over the sample session.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import rawpy

from pipeline.decode.stage import decode_capture, write_decoded
from pipeline.params import load_params
from pipeline.simulate.capture import simulate_capture


def _median_seconds(work: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        work()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def bench_decode(repeats: int = 5) -> int:
    """Time our decode against ``rawpy.postprocess()``; print medians and their ratio."""
    params = load_params("decode")
    with tempfile.TemporaryDirectory() as tmp:
        tmp_dir = Path(tmp)
        dng = simulate_capture(tmp_dir / "raw", medium="dry_brush", seed=11)

        def baseline() -> None:
            with rawpy.imread(str(dng)) as raw:
                raw.postprocess()

        def ours() -> None:
            write_decoded(decode_capture(dng, params), tmp_dir / "decoded")

        ours()  # warm-up: imports, OpenCV kernels, page cache
        baseline()
        t_base = _median_seconds(baseline, repeats)
        t_ours = _median_seconds(ours, repeats)
        megapixels = 2048 * 3072 / 1e6
        print(f"decode bench: {megapixels:.1f} MP simulated DNG, median of {repeats}")
        print(f"  rawpy postprocess() (baseline): {t_base:.3f} s")
        print(f"  our full decode:                {t_ours:.3f} s")
        print(f"  ratio ours / baseline:          {t_ours / t_base:.2f} (goal <= 2.0)")
        sample = sorted(Path("raw/sample").glob("*.dng"))
        if not sample:
            sample = [
                simulate_capture(tmp_dir / "sample", medium=m, seed=k)
                for k, m in enumerate(("dry_brush", "watercolour", "charcoal"))
            ]
        per_capture = [
            _median_seconds(lambda p=p: write_decoded(decode_capture(p, params), tmp_dir / "s"), 1)
            for p in sample
        ]
        print(
            f"  sample session: {len(sample)} captures, median "
            f"{statistics.median(per_capture):.3f} s per capture"
        )
    return 0


def _bench_exemplar(seed: int = 5):
    """A 512 × 512 exemplar at 10 px/mm: a wide dry-brush stroke, lightness and mask."""
    import numpy as np

    from pipeline.simulate.media import MEDIA, render_stroke
    from pipeline.simulate.strokes import random_stroke

    cell = (0.0, 0.0, 51.2, 51.2)
    geometry = random_stroke(np.random.default_rng(seed), cell, (7.0, 9.0))
    raster = render_stroke(geometry, MEDIA["dry_brush"], seed, 10.0, cell)
    lightness_L = 100.0 - 80.0 * raster.coverage
    return lightness_L, raster.coverage, raster.paint_region(10.0), geometry


def bench_vectorize(repeats: int = 5) -> int:
    """Spine solve (ours vs the explicit scipy graph) and the whole vectorize step."""
    import numpy as np

    from pipeline.vectorize.etf import edge_tangent_flow
    from pipeline.vectorize.graph_baseline import band_graph
    from pipeline.vectorize.spine import SpineWeights, dijkstra_etf, spine_graph
    from pipeline.vectorize.stage import vectorize_exemplar

    params = load_params("vectorize")
    weights = SpineWeights(params["w_f"], params["w_c"], params["p"], params["w_d"])
    lightness_L, alpha, mask, geometry = _bench_exemplar()
    start, end = geometry.spine_mm[0] * 10 - 0.5, geometry.spine_mm[-1] * 10 - 0.5
    tangent, _ = edge_tangent_flow(lightness_L / 100.0)

    def ours() -> None:
        dijkstra_etf(spine_graph(mask, tangent), start=start, end=end, weights=weights)

    def baseline() -> None:
        from scipy.sparse.csgraph import dijkstra

        from pipeline.vectorize.spine import fit_quartic, snap_to_band

        graph = spine_graph(mask, tangent)
        w = mask.shape[1]
        (sx, sy), (ex, ey) = snap_to_band(graph.band, start), snap_to_band(graph.band, end)
        _, pred = dijkstra(
            band_graph(graph, weights), indices=sy * w + sx, return_predecessors=True
        )
        nodes = [ey * w + ex]
        while nodes[-1] != sy * w + sx:
            nodes.append(int(pred[nodes[-1]]))
        path = np.array([[n % w, n // w] for n in nodes[::-1]], float)
        fit_quartic(path)

    def whole() -> None:
        vectorize_exemplar(lightness_L, alpha, mask, None, params)

    ours(), baseline(), whole()  # warm-up (numba compiles or loads its cache)
    t_ours, t_base = _median_seconds(ours, repeats), _median_seconds(baseline, repeats)
    t_whole = _median_seconds(whole, repeats)
    t_etf = _median_seconds(lambda: edge_tangent_flow(lightness_L / 100.0), repeats)
    print(f"vectorize bench: 512 x 512 exemplar, {int(mask.sum())} stroke px, median of {repeats}")
    print(f"  spine solve, ours (band + numba Dijkstra + quartic): {t_ours:.3f} s (goal <= 0.3)")
    print(f"  spine solve, baseline (numpy CSR graph + scipy):     {t_base:.3f} s")
    print(f"  ratio baseline / ours:                               {t_base / t_ours:.1f}x")
    print(f"  edge tangent flow alone:                             {t_etf:.3f} s")
    print(f"  whole vectorize step per exemplar:                   {t_whole:.3f} s (goal <= 1.0)")
    return 0


BENCHMARKS: dict[str, Callable[..., int]] = {"decode": bench_decode, "vectorize": bench_vectorize}
