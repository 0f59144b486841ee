"""The straightforward spine solver the compiled one is measured against (§0 speed of
docs/architecture.md).

The same §4.4.2 graph built explicitly in numpy (one CSR matrix of every band edge, costs
from :func:`pipeline.vectorize.spine.edge_cost`) and solved with
``scipy.sparse.csgraph.dijkstra``. ``python -m pipeline bench vectorize`` times both; the
tests check they find paths of the same cost.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from pipeline.vectorize.spine import OFFSETS, SpineGraph, SpineWeights, edge_cost, snap_to_band


def band_graph(graph: SpineGraph, weights: SpineWeights) -> csr_matrix:
    """Every edge between band pixels (32 directions, midpoint in the band), as CSR."""
    band = graph.band
    h, w = band.shape
    ys, xs = np.nonzero(band)
    tx, ty = graph.tangent[..., 0], graph.tangent[..., 1]
    rows, cols, costs = [], [], []
    for dx, dy in OFFSETS:
        x2, y2 = xs + dx, ys + dy
        ok = (x2 >= 0) & (y2 >= 0) & (x2 < w) & (y2 < h)
        x1, y1, x2, y2 = xs[ok], ys[ok], x2[ok], y2[ok]
        xm, ym = (2 * x1 + dx) // 2, (2 * y1 + dy) // 2
        ok = band[y2, x2] & band[ym, xm]
        x1, y1, x2, y2, xm, ym = (a[ok] for a in (x1, y1, x2, y2, xm, ym))
        length = float(np.hypot(dx, dy))
        f = np.abs(dx * tx[ym, xm] + dy * ty[ym, xm]) / length
        c = np.abs(tx[y1, x1] * tx[y2, x2] + ty[y1, x1] * ty[y2, x2])
        cost = edge_cost(
            length,
            f.astype(np.float64),
            c.astype(np.float64),
            graph.coherence[ym, xm],
            graph.centred[ym, xm],
            weights.w_f,
            weights.w_c,
            weights.p,
            weights.w_d,
        )
        rows.append(y1 * w + x1)
        cols.append(y2 * w + x2)
        costs.append(cost)
    return csr_matrix(
        (np.concatenate(costs), (np.concatenate(rows), np.concatenate(cols))), shape=(h * w, h * w)
    )


def baseline_path_cost(
    graph: SpineGraph, start_xy: np.ndarray, end_xy: np.ndarray, weights: SpineWeights
) -> float:
    """Cost of the shortest path found by scipy's Dijkstra on the explicit graph."""
    w = graph.band.shape[1]
    sx, sy = snap_to_band(graph.band, start_xy)
    ex, ey = snap_to_band(graph.band, end_xy)
    dist = dijkstra(band_graph(graph, weights), indices=sy * w + sx)
    return float(dist[ey * w + ex])
