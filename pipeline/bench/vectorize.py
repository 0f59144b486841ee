"""Vectorize benchmark: the spine solve against a scipy graph and scikit-image's MCP."""

from __future__ import annotations

from pipeline.bench.timing import bench_exemplar, median_seconds
from pipeline.params import load_params


def run(repeats: int = 5) -> int:
    """Spine solve (ours vs the explicit scipy graph and vs scikit-image's MCP on the same
    band) and the whole vectorize step."""
    import numpy as np

    from pipeline.vectorize.etf import edge_tangent_flow
    from pipeline.vectorize.graph_baseline import band_graph
    from pipeline.vectorize.spine import SpineWeights, dijkstra_etf, spine_graph
    from pipeline.vectorize.stage import vectorize_exemplar

    params = load_params("vectorize")
    weights = SpineWeights(params["w_f"], params["w_c"], params["p"], params["w_d"])
    lightness_L, alpha, mask, geometry = bench_exemplar()
    start, end = geometry.spine_mm[0] * 10 - 0.5, geometry.spine_mm[-1] * 10 - 0.5
    tangent, _ = edge_tangent_flow(lightness_L / 100.0)

    def ours() -> None:
        dijkstra_etf(spine_graph(mask, tangent), start=start, end=end, weights=weights)

    def baseline() -> None:
        from scipy.sparse.csgraph import dijkstra

        from pipeline.vectorize.spine import fit_polynomial, snap_to_band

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
        fit_polynomial(path)

    def mcp() -> None:
        # scikit-image's MCP on the same band: node costs only (the direction-free centring
        # term), since MCP cannot weigh an edge by its alignment with the flow.
        from skimage.graph import MCP_Geometric

        from pipeline.vectorize.spine import snap_to_band

        graph = spine_graph(mask, tangent)
        cost = np.where(graph.band, 1.0 + weights.w_d * (1.0 - graph.centred), np.inf)
        (sx, sy), (ex, ey) = snap_to_band(graph.band, start), snap_to_band(graph.band, end)
        solver = MCP_Geometric(cost, fully_connected=True)
        solver.find_costs([(sy, sx)], [(ey, ex)])
        solver.traceback((ey, ex))

    def whole() -> None:
        vectorize_exemplar(lightness_L, alpha, mask, None, params)

    ours(), baseline(), mcp(), whole()  # warm-up (numba compiles or loads its cache)
    t_ours, t_base = median_seconds(ours, repeats), median_seconds(baseline, repeats)
    t_mcp = median_seconds(mcp, repeats)
    t_whole = median_seconds(whole, repeats)
    t_etf = median_seconds(lambda: edge_tangent_flow(lightness_L / 100.0), repeats)
    print(f"vectorize bench: 512 x 512 exemplar, {int(mask.sum())} stroke px, median of {repeats}")
    print(f"  spine solve, ours (band + numba Dijkstra + quartic): {t_ours:.3f} s (goal <= 0.3)")
    print(f"  spine solve, baseline (numpy CSR graph + scipy):     {t_base:.3f} s")
    print(f"  ratio baseline / ours:                               {t_base / t_ours:.1f}x")
    print(f"  scikit-image MCP_Geometric, node costs only:         {t_mcp:.3f} s")
    print(f"  ratio MCP / ours:                                    {t_mcp / t_ours:.1f}x")
    print(f"  edge tangent flow alone:                             {t_etf:.3f} s")
    print(f"  whole vectorize step per exemplar:                   {t_whole:.3f} s (goal <= 1.0)")
    return 0
