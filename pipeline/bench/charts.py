"""Charts benchmark: KM training and compositing 1 M pairs per pigment model."""

from __future__ import annotations

import time

from pipeline.bench.timing import median_seconds


def run(repeats: int = 3) -> int:
    """KM training for N = 8 and compositing 1 M pairs per model, vs naive per-query KM."""
    import numpy as np
    from scipy.optimize import least_squares

    from pipeline.pigment.fitting import fit
    from pipeline.pigment.km import layer_reflectance
    from pipeline.pigment.objectives import Chart, km_arrays
    from pipeline.pigment.paints import THICKNESS, d65_weights, read_paints, synthetic_chart
    from pipeline.pigment.prediction import PigmentModel

    paints = read_paints()
    weights = d65_weights(paints.wavelengths_nm)
    table = synthetic_chart(paints, 8, THICKNESS["thin"], 1, weights)
    chart = Chart(table.B, table.C, table.S)
    t_train = median_seconds(lambda: fit(chart, "km", weights=weights, k=3), repeats)
    start = time.perf_counter()
    chosen = fit(chart, "km", weights=weights)
    t_choose = time.perf_counter() - start
    models = {
        m: PigmentModel(fit(chart, m, **({"weights": weights, "k": 3} if m == "km" else {})))
        for m in ("alpha", "rbf", "km")
    }
    rng = np.random.default_rng(0)
    pick = rng.integers(0, 8, (1_000_000, 2))
    mix = rng.uniform(0.2, 0.8, (1_000_000, 1))
    fg = table.B[pick[:, 0]] * mix + table.B[pick[:, 1]] * (1 - mix)
    bg = table.B[pick[:, 1]]
    print(f"charts bench: thin synthetic chart, N = 8, median of {repeats}")
    print(f"  KM training, K = 3 (4 restarts): {t_train:.1f} s (goal <= 60)")
    print(
        f"  KM training, K chosen by validation on the chart: {t_choose:.1f} s, once "
        f"(K = {chosen['k']}; validation ΔE76 per K "
        f"{ {k: round(e, 2) for k, e in chosen['k_validation'].items()} })"
    )
    for method, model in models.items():
        kwargs = {"refine": False} if method == "km" else {}
        start = time.perf_counter()
        model.predict(fg[:30000], bg[:30000], **kwargs)  # KM builds its Lab -> m table here
        warm = time.perf_counter() - start
        seconds = median_seconds(lambda m=model, k=kwargs: m.predict(fg, bg, **k), repeats)
        print(
            f"  composite 1 M pairs with {method:5s}: {seconds:.2f} s"
            + (
                f" (goal <= 1; table built once per model in {warm:.2f} s)"
                if method == "km"
                else ""
            )
        )
    log_s, log_a, _, xi, bands = km_arrays(models["km"].record)

    def naive(q_f: np.ndarray) -> None:
        def residual(m):
            A, S = m @ np.exp(log_a), m @ np.exp(log_s)
            return bands.Lab(layer_reflectance(A, S, 1.0, xi)) - q_f

        least_squares(residual, np.full(log_s.shape[0], 1 / 3), bounds=(0, 1))

    sample = fg[:200]
    t_naive = median_seconds(lambda: [naive(q) for q in sample], 1) / len(sample) * 2
    t_km = median_seconds(lambda: models["km"].predict(fg, bg, refine=False), 1) / len(fg)
    print(
        f"  naive per-query KM (two least-squares solves per pair): {t_naive * 1e3:.2f} ms/pair "
        f"-> {t_naive * 1e6:.0f} s per 1 M; ours {t_km * 1e6:.2f} us/pair "
        f"({t_naive / t_km:.0f}x)"
    )
    return 0
