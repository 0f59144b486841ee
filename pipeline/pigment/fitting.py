"""Fitting the pigment models on a compositing chart (dissertation §5.5): the build side.

``fit(chart, method)`` returns the model's JSON record (plain lists, never pickles), which a
pigment library releases and :class:`pipeline.pigment.prediction.PigmentModel` predicts from.

- ``alpha`` (§5.5.1, Eq. 5.2–5.3): one optimised alpha and an intrinsic colour per base
  pigment;
- ``rbf`` (§5.5.2, Eq. 5.6–5.9): augmented radial basis interpolation on the 6-D
  (background, foreground) input, linear kernel plus a linear polynomial;
- ``km`` (§5.5.3, Eq. 5.10–5.17): K primaries (default 3) with spectral scattering and
  absorption at L = 8 wavelength bands, mixing proportions per base pigment and a substrate
  spectrum, fitted with the regularisers of Eq. 5.15–5.17 by bounded least squares from
  several random starts. Scale-aware smoothness: the absorption and scattering spectra
  are fitted as logarithms and the smoothness prior penalises differences of logs, so it
  is blind to the overall scale of the coefficients (a thick chart's large, sharp
  absorption is not flattened the way w_p = 60 on raw values flattens it).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

import numpy as np
from scipy.optimize import least_squares

from pipeline.errors import InputError
from pipeline.parallel import ordered_map
from pipeline.pigment.km import SpectralWeights
from pipeline.pigment.objectives import (
    KM_WEIGHTS,
    Chart,
    KMLayout,
    alpha_bounds,
    alpha_residuals,
    km_arrays,
    km_bounds,
    km_residuals,
    solve_batched,
)


def fit_alpha(chart: Chart, seed: int = 0) -> dict:
    """Eq. 5.2–5.3: α and intrinsic colours β minimising the base and composite errors."""
    n = len(chart.B)
    rng = np.random.default_rng(seed)
    lo, hi = alpha_bounds(n)
    x0 = np.concatenate(
        [
            [0.5],
            np.stack(
                [rng.uniform(20, 80, n), rng.uniform(-20, 20, n), rng.uniform(-20, 20, n)], axis=1
            ).ravel(),
        ]
    )
    result = least_squares(alpha_residuals, x0, bounds=(lo, hi), args=(chart,))
    return {
        "method": "alpha",
        "alpha": float(result.x[0]),
        "beta": result.x[1:].reshape(n, 3).tolist(),
        "chart": chart.to_json(),
    }


def fit_rbf(chart: Chart) -> dict:
    """Eq. 5.6–5.9: augmented RBF, φ(r) = r, polynomial {1, x} on x = (B_i, B_j) ∈ R⁶."""
    n = len(chart.B)
    X = np.concatenate(
        [np.repeat(chart.B, n, axis=0), np.tile(chart.B, (n, 1))], axis=1
    )  # row t = (i, j): (background B_i, foreground B_j)
    values = chart.C.reshape(n * n, 3)
    phi = np.linalg.norm(X[:, None, :] - X[None, :, :], axis=2)
    P = np.concatenate([np.ones((len(X), 1)), X], axis=1)
    system = np.block([[phi, P], [P.T, np.zeros((P.shape[1], P.shape[1]))]])
    rhs = np.concatenate([values, np.zeros((P.shape[1], 3))])
    solution = np.linalg.lstsq(system, rhs, rcond=None)[0]
    return {
        "method": "rbf",
        "centres": X.tolist(),
        "lambda": solution[: len(X)].tolist(),
        "gamma": solution[len(X) :].tolist(),
    }


N_BANDS = 8


def band_groups(n_wavelengths: int, n_bands: int = N_BANDS) -> list[np.ndarray]:
    """The wavelength samples of each of L uniformly spaced bands (in order, as even as
    the count allows)."""
    return np.array_split(np.arange(n_wavelengths), n_bands)


def band_weights(weights: SpectralWeights, n_bands: int = N_BANDS) -> SpectralWeights:
    """L uniformly spaced wavelength bands: the XYZ weights summed over each band."""
    groups = band_groups(len(weights.wavelengths_nm), n_bands)
    return SpectralWeights(
        np.array([weights.wavelengths_nm[g].mean() for g in groups]),
        np.array([weights.matrix[g].sum(axis=0) for g in groups]),
    )


def _km_restart(
    x0: np.ndarray, chart: Chart, layout: KMLayout, bands: SpectralWeights, max_nfev: int
):
    """One start of :func:`fit_km`'s least squares (module level, for worker processes)."""
    lo, hi = km_bounds(layout)
    return solve_batched(
        lambda t: km_residuals(t, chart, layout, bands, KM_WEIGHTS), x0, lo, hi, max_nfev
    )


K_CANDIDATES = (3, 4)
"""Primaries :func:`fit_km` chooses among by validation on the chart itself: five paints
mix a chart, three primaries cannot always fit it, and four may not be recoverable from one
colour."""


def km_primaries(value: object, where: str = "params.yaml: charts.k") -> int | None:
    """A setting of the number of KM primaries: ``auto`` (None: chosen per chart, see
    :func:`fit_km`) or a whole number 1–6.

    Raises
    ------
    InputError
        Anything else.
    """
    if value == "auto" or value is None:
        return None
    if isinstance(value, int | str) and str(value).isdigit() and 1 <= int(value) <= 6:
        return int(value)
    raise InputError(where, f"{value!r} primaries", "set auto or a whole number 1-6")


def fit_km(
    chart: Chart,
    weights: SpectralWeights,
    k: int | None = None,
    restarts: int = 4,
    seed: int = 0,
    max_nfev: int = 300,
    n_bands: int = N_BANDS,
) -> dict:
    """Eq. 5.13–5.17 by bounded least squares from ``restarts`` random starts, at
    ``n_bands`` wavelength bands (:func:`band_weights`).

    The starts are drawn in order from ``seed`` and solved on every core
    (:func:`pipeline.parallel.ordered_map`); the lowest cost wins, the first on a tie.
    ``k=None`` fits each of :data:`K_CANDIDATES` and keeps the one whose
    :func:`validation_error` on this chart is lowest (the smaller K on a tie); the record's
    ``k_validation`` holds every candidate's error.
    """
    if k is None:
        records = [
            fit_km(chart, weights, c, restarts, seed, max_nfev, n_bands) for c in K_CANDIDATES
        ]
        errors = [validation_error(chart, record) for record in records]
        best = records[int(np.argmin(errors))]
        return {
            **best,
            "k_validation": {str(c): e for c, e in zip(K_CANDIDATES, errors, strict=True)},
        }
    bands = band_weights(weights, n_bands)
    layout = KMLayout(len(chart.B), k, bands.matrix.shape[0])
    rng = np.random.default_rng(seed)
    starts = [
        np.concatenate(
            [
                rng.uniform(-3, 1, 2 * k * layout.L),
                rng.dirichlet(np.ones(k), layout.n).ravel(),
                rng.uniform(0.8, 1.0, layout.L),
            ]
        )
        for _ in range(restarts)
    ]
    solve = partial(_km_restart, chart=chart, layout=layout, bands=bands, max_nfev=max_nfev)
    best = None
    for result in ordered_map(solve, starts, desc="KM restarts", unit="start"):
        if best is None or result.cost < best.cost:
            best = result
    return _km_record(best, chart, layout, bands)


def _km_record(result, chart: Chart, layout: KMLayout, bands: SpectralWeights) -> dict:
    log_s, log_a, m, xi = layout.split(result.x)
    return {
        "method": "km",
        "k": layout.k,
        "bands": bands.to_json(),
        "log_s": log_s.tolist(),
        "log_a": log_a.tolist(),
        "m": m.tolist(),
        "xi": xi.tolist(),
        "cost": float(result.cost),
        "chart": chart.to_json(),
    }


VALIDATION_NFEV = 100
"""Least-squares evaluations of each warm-started refit in :func:`validation_error`."""


def validation_error(chart: Chart, record: dict) -> float:
    """Mean ΔE76 of a KM model's hold-one-out on its own training chart (§5.6.1).

    Each base pigment j in turn is left out: the model is refitted on the rest, starting
    from ``record``'s coefficients and the other pigments' proportions, and predicts j's
    composites (j over every other base, every other base over j, j over j) from their
    colours, as a held-out paint is predicted. Only the chart the model was fitted on is
    used. The folds run on every core (:func:`pipeline.parallel.ordered_map`).
    """
    folds = [(chart, record, j) for j in range(len(chart.B))]
    errors = ordered_map(_validation_fold, folds, desc="KM validation", unit="fold")
    return float(np.mean(np.concatenate(list(errors))))


def _validation_fold(job: tuple[Chart, dict, int]) -> np.ndarray:
    """ΔE76 of pigment j's composites predicted by ``record`` refitted without j."""
    from pipeline.pigment.prediction import predict

    chart, record, j = job
    log_s, log_a, m, xi, bands = km_arrays(record)
    n, k = m.shape
    train = chart.without(j)
    layout = KMLayout(n - 1, k, len(xi))
    x0 = np.concatenate([log_s.ravel(), log_a.ravel(), np.delete(m, j, 0).ravel(), xi])
    x0 = np.clip(x0, *km_bounds(layout))
    result = _km_restart(x0, train, layout, bands, VALIDATION_NFEV)
    inner = _km_record(result, train, layout, bands)
    bg, fg, truth = chart.held_out(j)
    return np.linalg.norm(predict(inner, fg, bg) - truth, axis=1)


FITS: dict[str, Callable[..., dict]] = {"alpha": fit_alpha, "rbf": fit_rbf, "km": fit_km}
"""Model name → its fitting function."""


def fit(chart: Chart, method: str = "km", **kwargs) -> dict:
    """Train ``method`` on a chart (``km`` needs ``weights=``, the spectral weights)."""
    if method not in FITS:
        raise ValueError(f"unknown pigment model {method!r}; choose {', '.join(FITS)}")
    return FITS[method](chart, **kwargs)
