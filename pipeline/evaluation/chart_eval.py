"""Hold-one-out evaluation of pigment models on compositing charts (dissertation §5.6.1).

For each base pigment i: remove row and column i, refit, predict i's composites (i over
every other base, every other base over i, i over i) from their colours, and compare with
the chart. Each query is *outside* when its 6-D point (background, foreground) lies outside
the convex hull of the remaining chart's points, else *near* (Table 5.1's split).
Errors are ΔE76 (the dissertation's L2 in CIELAB) and ΔE2000.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linprog

from pipeline.colorimetry.colour_science import colour
from pipeline.parallel import ordered_map
from pipeline.pigment.fitting import N_BANDS, band_groups, band_weights, fit
from pipeline.pigment.km import SpectralWeights, layer_reflectance
from pipeline.pigment.objectives import Chart
from pipeline.pigment.paints import (
    PRIMARIES,
    THICKNESS,
    ChartTable,
    Paints,
    d65_weights,
    read_paints,
    synthetic_chart,
)
from pipeline.pigment.prediction import predict

TABLE_5_1 = {
    "thin": {"alpha": (3.02, 2.40, 2.71), "rbf": (1.30, 0.87, 1.09), "km": (0.41, 0.34, 0.38)},
    "thick": {"alpha": (11.90, 8.74, 10.32), "rbf": (5.53, 4.49, 5.01), "km": (2.51, 2.04, 2.28)},
}
"""The dissertation's synthetic-chart results (outside, near, all), ΔE76."""


def inside_hull(points: np.ndarray, query: np.ndarray) -> bool:
    """Whether ``query`` is a convex combination of ``points`` (an LP feasibility test)."""
    n = len(points)
    result = linprog(
        np.zeros(n),
        A_eq=np.vstack([points.T, np.ones((1, n))]),
        b_eq=np.concatenate([query, [1.0]]),
        bounds=[(0, None)] * n,
        method="highs",
    )
    return bool(result.status == 0)


def hold_one_out(chart: Chart, method: str, **fit_kwargs) -> dict:
    """ΔE76 and ΔE2000 of every held-out composite, split near / outside; for KM also the
    primaries of each fold's model (``k_per_fold``: chosen on that fold's training chart
    alone when ``k`` is None)."""
    n = len(chart.B)
    errors = {"de76": {"near": [], "outside": []}, "de2000": {"near": [], "outside": []}}
    primaries = []
    for i in range(n):
        train = chart.without(i)
        model = fit(train, method, **fit_kwargs)
        primaries.append(model.get("k"))
        bg, fg, truth = chart.held_out(i)
        predicted = predict(model, fg, bg)
        m = len(train.B)
        points = np.concatenate([np.repeat(train.B, m, axis=0), np.tile(train.B, (m, 1))], axis=1)
        de76 = np.linalg.norm(predicted - truth, axis=1)
        de00 = np.asarray(colour.delta_E(predicted, truth, method="CIE 2000"))
        for k in range(len(truth)):
            where = "near" if inside_hull(points, np.concatenate([bg[k], fg[k]])) else "outside"
            errors["de76"][where].append(float(de76[k]))
            errors["de2000"][where].append(float(de00[k]))
    result = {
        metric: {
            "near": float(np.mean(split["near"])) if split["near"] else None,
            "outside": float(np.mean(split["outside"])) if split["outside"] else None,
            "all": float(np.mean(split["near"] + split["outside"])),
            "n_near": len(split["near"]),
            "n_outside": len(split["outside"]),
        }
        for metric, split in errors.items()
    }
    return {**result, "k_per_fold": primaries} if method == "km" else result


CHART_SEEDS = (1, 2, 3)
METHODS = ("alpha", "rbf", "km")


def band_floor(paints: Paints, table: ChartTable, weights: SpectralWeights, n_bands: int) -> float:
    """Mean ΔE76 between a synthetic chart and the same chart computed from its five
    paints' K and S averaged over ``n_bands`` bands: what a KM model at that many bands
    misses even with the paints' own coefficients (a fitted model may do better, its
    coefficients being free)."""
    primaries = paints.select(PRIMARIES)
    groups = band_groups(len(paints.wavelengths_nm), n_bands)
    A, S = (
        np.stack([(table.concentrations @ v)[:, g].mean(axis=1) for g in groups], axis=1)
        for v in (primaries.K, primaries.S)
    )
    bands = band_weights(weights, n_bands)
    base = layer_reflectance(A, S, table.thickness, np.ones(n_bands))
    over = layer_reflectance(A[None], S[None], table.thickness, base[:, None])
    errors = np.concatenate(
        [
            np.linalg.norm(bands.Lab(base) - table.B, axis=-1).ravel(),
            np.linalg.norm(bands.Lab(over) - table.C, axis=-1).ravel(),
        ]
    )
    return float(errors.mean())


def _one_chart(job: tuple[str, int, int, str, int | None, int]) -> tuple[str, int, dict]:
    name, seed, n, paints_path, k, n_bands = job
    paints = read_paints(paints_path)
    weights = d65_weights(paints.wavelengths_nm)
    table = synthetic_chart(paints, n, THICKNESS[name], seed, weights)
    chart = Chart(table.B, table.C, table.S)
    results = {}
    for method in METHODS:
        kwargs = {"weights": weights, "k": k, "n_bands": n_bands} if method == "km" else {}
        results[method] = hold_one_out(chart, method, **kwargs)
    results["band_floor"] = band_floor(paints, table, weights, n_bands)
    return name, seed, results


def evaluate_charts(
    paints_path: str | None,
    n: int = 8,
    seeds=CHART_SEEDS,
    k: int | None = None,
    n_bands: int = N_BANDS,
) -> dict:
    """Hold-one-out on thin and thick synthetic charts, averaged over chart seeds; the
    charts are spread over every core (:func:`pipeline.parallel.ordered_map`). ``k``: the
    KM model's primaries (None: chosen per fold, :func:`pipeline.pigment.fitting.fit_km`);
    ``n_bands``: its wavelength bands.

    Returns ``{"de76": {"thin": {"alpha": {"near", "outside", "all"}, ...}, ...},
    "de2000": {...}, "band_floor": {"thin", "thick"}, "per_seed": [...]}``
    (:func:`band_floor`, mean over the seeds).
    """
    jobs = [
        (name, seed, n, paints_path, k, n_bands) for name in ("thin", "thick") for seed in seeds
    ]
    done = list(ordered_map(_one_chart, jobs, desc="hold-one-out", unit="chart"))
    out: dict = {"de76": {}, "de2000": {}, "per_seed": [], "bands": n_bands}
    out["band_floor"] = {
        name: float(np.mean([r["band_floor"] for c, _, r in done if c == name]))
        for name in ("thin", "thick")
    }
    for metric in ("de76", "de2000"):
        for name in ("thin", "thick"):
            out[metric][name] = {}
            for method in METHODS:
                runs = [r[method][metric] for c, _, r in done if c == name]
                out[metric][name][method] = {
                    key: float(np.mean([run[key] for run in runs if run[key] is not None]))
                    for key in ("near", "outside", "all")
                }
    out["per_seed"] = [
        {
            "chart": c,
            "seed": s,
            **{m: r[m]["de76"]["all"] for m in METHODS},
            "km_k": r["km"]["k_per_fold"],
        }
        for c, s, r in done
    ]
    return out


def table_5_1(result: dict) -> str:
    """Our hold-one-out ΔE76 beside the dissertation's Table 5.1 (outside / near / all)."""
    header = "ours: outside  near   all   Table 5.1: outside  near   all"
    lines = [f"{'chart':7s}{'method':7s}{header}"]
    for name in ("thin", "thick"):
        for method in METHODS:
            ours = result["de76"][name][method]
            paper = TABLE_5_1[name][method]
            lines.append(
                f"{name:7s}{method:7s}{ours['outside']:14.2f}{ours['near']:6.2f}{ours['all']:6.2f}"
                f"   {paper[0]:17.2f}{paper[1]:6.2f}{paper[2]:6.2f}"
            )
    return "\n".join(lines)
