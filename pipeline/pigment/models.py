"""Pigment compositing models behind one registry (dissertation §5.5).

``fit(chart, method)`` trains a model on a compositing chart; ``predict(model, fg, bg)``
predicts the colour of foreground ``fg`` glazed over background ``bg`` (CIELAB, any leading
shape). Models are plain dicts of lists (JSON-serialisable); numpy and scipy only, so the
runtime can composite with them.

- ``alpha`` (§5.5.1, Eq. 5.2–5.5): one optimised alpha and an intrinsic colour per base
  pigment; per-query refinement when the prediction leaves L* ∈ [0, 100];
- ``rbf`` (§5.5.2, Eq. 5.6–5.9): augmented radial basis interpolation on the 6-D
  (background, foreground) input, linear kernel plus a linear polynomial;
- ``km`` (§5.5.3, Eq. 5.10–5.21): K primaries (default 3) with spectral scattering and
  absorption at L = 8 wavelength bands, mixing proportions per base pigment and a substrate
  spectrum, fitted with the regularisers of Eq. 5.15–5.17 by bounded least squares from
  several random starts. Scale-aware smoothness: the absorption and scattering spectra
  are fitted as logarithms and the smoothness prior penalises differences of logs, so it
  is blind to the overall scale of the coefficients (a thick chart's large, sharp
  absorption is not flattened the way w_p = 60 on raw values flattens it). Prediction
  solves the query's proportions (Eq. 5.18) from a precomputed table refined by a few
  Gauss–Newton steps, composites by Eq. 5.19, and for a query colour outside the chart's
  gamut re-optimises the model with the query in it (Eq. 5.20–5.21).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial import Delaunay, cKDTree

from pipeline.pigment.km import SpectralWeights, layer_reflectance


@dataclass(frozen=True)
class Chart:
    """Chart colours (CIELAB): base ``B`` (N, 3), composites ``C`` (N, N, 3), substrate ``S``."""

    B: np.ndarray
    C: np.ndarray
    S: np.ndarray

    def without(self, i: int) -> Chart:
        """The chart with pigment i's row and column removed (§5.6.1 hold-one-out)."""
        keep = [k for k in range(len(self.B)) if k != i]
        return Chart(self.B[keep], self.C[np.ix_(keep, keep)], self.S)


# ---------------------------------------------------------------- alpha (§5.5.1)

W_COMPOSITE = 1.0
W_QUERY_ALPHA = 3.0


def _alpha_residuals(theta: np.ndarray, chart: Chart) -> np.ndarray:
    n = len(chart.B)
    alpha, beta = theta[0], theta[1:].reshape(n, 3)
    b = alpha * beta + (1 - alpha) * chart.S
    c = alpha * beta[None, :, :] + (1 - alpha) * b[:, None, :]
    return np.concatenate([(chart.B - b).ravel(), np.sqrt(W_COMPOSITE / n) * (chart.C - c).ravel()])


def _alpha_bounds(n: int) -> tuple[np.ndarray, np.ndarray]:
    lo = np.concatenate([[0.0], np.tile([0.0, -200.0, -200.0], n)])
    hi = np.concatenate([[1.0], np.tile([100.0, 200.0, 200.0], n)])
    return lo, hi


def fit_alpha(chart: Chart, seed: int = 0) -> dict:
    """Eq. 5.2–5.3: α and intrinsic colours β minimising the base and composite errors."""
    n = len(chart.B)
    rng = np.random.default_rng(seed)
    lo, hi = _alpha_bounds(n)
    x0 = np.concatenate(
        [
            [0.5],
            np.stack(
                [rng.uniform(20, 80, n), rng.uniform(-20, 20, n), rng.uniform(-20, 20, n)], axis=1
            ).ravel(),
        ]
    )
    result = least_squares(_alpha_residuals, x0, bounds=(lo, hi), args=(chart,))
    return {
        "method": "alpha",
        "alpha": float(result.x[0]),
        "beta": result.x[1:].reshape(n, 3).tolist(),
        "chart": {"B": chart.B.tolist(), "C": chart.C.tolist(), "S": chart.S.tolist()},
    }


def predict_alpha(model: dict, fg: np.ndarray, bg: np.ndarray) -> np.ndarray:
    """Eq. 5.4, with the Eq. 5.5 refinement for predictions outside L* ∈ [0, 100]."""
    alpha, S = model["alpha"], np.array(model["chart"]["S"])
    out = bg * (1 - alpha) + fg - (1 - alpha) * S
    bad = np.nonzero((out[..., 0] < 0) | (out[..., 0] > 100))
    if len(bad[0]) == 0:
        return out
    chart = Chart(*(np.array(model["chart"][k]) for k in ("B", "C", "S")))
    n = len(chart.B)
    lo, hi = _alpha_bounds(n)
    for index in zip(*bad, strict=True):
        q_f, q_b = fg[index], bg[index]

        def residuals(theta, q_f=q_f):
            a, q = theta[0], theta[-3:]
            query = np.sqrt(W_QUERY_ALPHA) * (q_f - a * q - (1 - a) * S)
            return np.concatenate([_alpha_residuals(theta[:-3], chart), query])

        x0 = np.concatenate(
            [[alpha], np.ravel(model["beta"]), (q_f - (1 - alpha) * S) / max(alpha, 1e-3)]
        )
        x0[-3] = np.clip(x0[-3], 0, 100)
        x0[-2:] = np.clip(x0[-2:], -200, 200)
        result = least_squares(
            residuals,
            x0,
            bounds=(np.concatenate([lo, [0, -200, -200]]), np.concatenate([hi, [100, 200, 200]])),
        )
        a, q = result.x[0], result.x[-3:]
        out[index] = q_b * (1 - a) + a * q
    return out


# ---------------------------------------------------------------- rbf (§5.5.2)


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


def predict_rbf(model: dict, fg: np.ndarray, bg: np.ndarray, chunk: int = 65536) -> np.ndarray:
    """Eq. 5.7 at query points (Q_b, Q_f)."""
    centres, lam = np.array(model["centres"]), np.array(model["lambda"])
    gamma = np.array(model["gamma"])
    query = np.concatenate([bg, fg], axis=-1).reshape(-1, 6)
    out = np.empty((len(query), 3))
    for start in range(0, len(query), chunk):
        q = query[start : start + chunk]
        d = np.sqrt(
            np.maximum(
                (q * q).sum(1)[:, None] - 2 * q @ centres.T + (centres * centres).sum(1)[None], 0
            )
        )
        out[start : start + chunk] = d @ lam + gamma[0] + q @ gamma[1:]
    return out.reshape(fg.shape)


# ---------------------------------------------------------------- km (§5.5.3)

KM_WEIGHTS = {
    "w_composite": 1.0,
    "w_sum": 1.5,
    "w_p": 1.0,
    "w_s": 60.0,
    "w_xi": 1.0,
    "w_query": 3.0,
}
"""§5.5.3's weights, except w_p: on log coefficients the dissertation's 60 over-smooths
(measured on the thin N = 8 chart: training ΔE76 1.60 with 60, 0.57 with 1)."""
N_BANDS = 8


def band_weights(weights: SpectralWeights, n_bands: int = N_BANDS) -> SpectralWeights:
    """L uniformly spaced wavelength bands: the XYZ weights summed over each band."""
    groups = np.array_split(np.arange(len(weights.wavelengths_nm)), n_bands)
    return SpectralWeights(
        np.array([weights.wavelengths_nm[g].mean() for g in groups]),
        np.array([weights.matrix[g].sum(axis=0) for g in groups]),
    )


@dataclass(frozen=True)
class _KMLayout:
    n: int
    k: int
    L: int

    @property
    def size(self) -> int:
        return 2 * self.k * self.L + self.n * self.k + self.L

    def split(self, theta: np.ndarray):
        """θ (..., size) → log s (.., K, L), log a, m (.., N, K), ξ (.., L)."""
        kL = self.k * self.L
        log_s = theta[..., :kL].reshape(*theta.shape[:-1], self.k, self.L)
        log_a = theta[..., kL : 2 * kL].reshape(*theta.shape[:-1], self.k, self.L)
        m = theta[..., 2 * kL : 2 * kL + self.n * self.k].reshape(*theta.shape[:-1], self.n, self.k)
        xi = theta[..., 2 * kL + self.n * self.k :]
        return log_s, log_a, m, xi


def _mix(m: np.ndarray, log_s: np.ndarray, log_a: np.ndarray):
    """A and S of mixtures: (..., N, K) proportions × (..., K, L) coefficients."""
    return m @ np.exp(log_a), m @ np.exp(log_s)


def _km_residuals(
    theta: np.ndarray,
    chart: Chart,
    layout: _KMLayout,
    bands: SpectralWeights,
    w: dict,
    query: np.ndarray | None = None,
    xi_fixed: np.ndarray | None = None,
):
    """Residuals of Eq. 5.13 (or 5.20 with a query), batched over leading axes of θ."""
    log_s, log_a, m, xi = layout.split(theta[..., : layout.size])
    if xi_fixed is not None:
        xi = np.broadcast_to(xi_fixed, xi.shape)
    n = layout.n
    A, S = _mix(m, log_s, log_a)  # (..., N, L)
    r = layer_reflectance(A, S, 1.0, xi[..., None, :])
    b = bands.Lab(r)
    c = bands.Lab(
        layer_reflectance(A[..., None, :, :], S[..., None, :, :], 1.0, r[..., :, None, :])
    )
    batch = theta.shape[:-1]
    parts = [
        (chart.B - b).reshape(*batch, -1),
        np.sqrt(w["w_composite"] / n) * (chart.C - c).reshape(*batch, -1),
        np.sqrt(w["w_xi"]) * (chart.S - bands.Lab(xi)).reshape(*batch, -1),
        np.sqrt(w["w_sum"] / layout.k) * (1 - m.sum(-1)),
        np.sqrt(w["w_p"] * n / ((layout.L - 1) * layout.k))
        * np.concatenate([np.diff(log_s, axis=-1), np.diff(log_a, axis=-1)], -1).reshape(
            *batch, -1
        ),
        np.sqrt(w["w_s"] * n / (layout.L - 1)) * np.diff(xi, axis=-1),
    ]
    if query is not None:
        m_q = theta[..., layout.size :]
        A_q, S_q = _mix(m_q[..., None, :], log_s, log_a)
        q = bands.Lab(layer_reflectance(A_q[..., 0, :], S_q[..., 0, :], 1.0, xi))
        parts.append(np.sqrt(w["w_query"]) * (query - q))
        prior = np.sqrt(_inversion_sum_weight(layout.k))
        parts.append(prior * (1 - m_q.sum(-1, keepdims=True)))
    return np.concatenate(parts, axis=-1)


def _solve_batched(fun: Callable, x0: np.ndarray, lo: np.ndarray, hi: np.ndarray, max_nfev: int):
    """Bounded least squares with a forward-difference Jacobian evaluated in one batch."""

    def jac(x):
        step = 1e-6 * np.maximum(1.0, np.abs(x))
        step = np.where(x + step > hi, -step, step)
        probes = x[None, :] + np.diag(step)
        return ((fun(probes) - fun(x)[None, :]) / step[:, None]).T

    return least_squares(fun, x0, jac=jac, bounds=(lo, hi), max_nfev=max_nfev, x_scale="jac")


def _km_bounds(layout: _KMLayout, extra: int = 0) -> tuple[np.ndarray, np.ndarray]:
    kL = layout.k * layout.L
    lo = np.concatenate([np.full(2 * kL, -12.0), np.zeros(layout.n * layout.k + layout.L + extra)])
    hi = np.concatenate([np.full(2 * kL, 6.0), np.ones(layout.n * layout.k + layout.L + extra)])
    return lo, hi


def _km_restart(
    x0: np.ndarray, chart: Chart, layout: _KMLayout, bands: SpectralWeights, max_nfev: int
):
    """One start of :func:`fit_km`'s least squares (module level, for worker processes)."""
    lo, hi = _km_bounds(layout)
    return _solve_batched(
        lambda t: _km_residuals(t, chart, layout, bands, KM_WEIGHTS), x0, lo, hi, max_nfev
    )


def fit_km(
    chart: Chart,
    weights: SpectralWeights,
    k: int = 3,
    restarts: int = 4,
    seed: int = 0,
    max_nfev: int = 300,
) -> dict:
    """Eq. 5.13–5.17 by bounded least squares from ``restarts`` random starts.

    The starts are drawn in order from ``seed`` and solved on every core
    (:func:`pipeline.parallel.ordered_map`); the lowest cost wins, the first on a tie.
    """
    # Fitting is build side: the runtime imports this module for predict (numpy and scipy).
    from pipeline.parallel import ordered_map

    bands = band_weights(weights)
    layout = _KMLayout(len(chart.B), k, bands.matrix.shape[0])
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
    log_s, log_a, m, xi = layout.split(best.x)
    return {
        "method": "km",
        "k": k,
        "bands": bands.to_json(),
        "log_s": log_s.tolist(),
        "log_a": log_a.tolist(),
        "m": m.tolist(),
        "xi": xi.tolist(),
        "cost": float(best.cost),
        "chart": {"B": chart.B.tolist(), "C": chart.C.tolist(), "S": chart.S.tolist()},
    }


def _km_arrays(model: dict):
    return (
        np.array(model["log_s"]),
        np.array(model["log_a"]),
        np.array(model["m"]),
        np.array(model["xi"]),
        SpectralWeights.from_json(model["bands"]),
    )


def _inversion_sum_weight(k: int) -> float:
    """Weight of the sum-to-one prior on a query's proportions (Eq. 5.18, 5.20).

    With K ≥ 4 primaries many proportions give the same colour, and the colour alone picked
    ones far from the chart's (sums near 2 where the fit's were near 1: a K = 4 model that
    reproduced its thick training chart within 0.66 ΔE76 with its fitted proportions
    predicted it 7.4 off). The sum-to-one regulariser the chart's own proportions were
    fitted with (Eq. 5.13, ``w_sum / K``) picks those painted as the chart was. With K ≤ 3
    the colour fixes the proportions, and the prior is left out: there it only biased them
    (and the bulk table's interpolation drifted twice as far from the per-query solve).
    """
    return KM_WEIGHTS["w_sum"] / k if k > 3 else 0.0


def _proportions(
    colours: np.ndarray, log_s, log_a, xi, bands, table_steps: int = 21, iterations: int = 12
) -> np.ndarray:
    """Eq. 5.18 for many colours at once: table lookup, then projected Gauss–Newton steps.

    The proportions minimise ``|c − Lab(m)|² + w (1 − Σ m)²``, ``w`` from
    :func:`_inversion_sum_weight`.
    """
    k = log_s.shape[0]
    w = _inversion_sum_weight(k)
    grid = np.stack(np.meshgrid(*[np.linspace(0, 1, table_steps)] * k, indexing="ij"), -1)
    grid = grid.reshape(-1, k)
    grid = grid[grid.sum(1) > 0]

    def lab_of(m):
        A, S = m @ np.exp(log_a), m @ np.exp(log_s)
        return bands.Lab(layer_reflectance(A, S, 1.0, xi))

    # The nearest table entry under the same objective: (Lab, √w (1 − Σ m)) against (c, 0).
    table = np.concatenate([lab_of(grid), np.sqrt(w) * (1 - grid.sum(1))[:, None]], axis=1)
    _, nearest = cKDTree(table).query(np.concatenate([colours, np.zeros((len(colours), 1))], 1))
    m = grid[nearest].astype(np.float64)
    for _ in range(iterations):
        base = lab_of(m)
        J = np.stack(
            [(lab_of(np.clip(m + 1e-5 * np.eye(k)[j], 0, 1)) - base) / 1e-5 for j in range(k)],
            axis=-1,
        )  # (n, 3, k)
        JTJ = np.einsum("nik,nil->nkl", J, J) + w * np.ones((k, k)) + 1e-6 * np.eye(k)
        JTr = np.einsum("nik,ni->nk", J, colours - base) + w * (1 - m.sum(1))[:, None]
        m = np.clip(m + np.linalg.solve(JTJ, JTr[..., None])[..., 0], 0, 1)
    return m


def _refine(model: dict, query: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. 5.20–5.21: re-fit σ and m with the query in the objective; ξ fixed."""
    log_s, log_a, m, xi, bands = _km_arrays(model)
    chart = Chart(*(np.array(model["chart"][key]) for key in ("B", "C", "S")))
    layout = _KMLayout(len(chart.B), log_s.shape[0], len(xi))
    lo, hi = _km_bounds(layout, extra=layout.k)
    nearest = int(np.argmin(np.linalg.norm(chart.B - query, axis=1)))
    x0 = np.concatenate([log_s.ravel(), log_a.ravel(), m.ravel(), xi, m[nearest]])
    result = _solve_batched(
        lambda t: _km_residuals(t, chart, layout, bands, KM_WEIGHTS, query, xi), x0, lo, hi, 100
    )
    s_hat, a_hat, _, _ = layout.split(result.x[: layout.size])
    return s_hat, a_hat, result.x[layout.size :]


BULK_QUERIES = 20_000
"""Above this many queries, proportions come from a precomputed Lab → m table."""
LUT_STEPS = 33
_LUTS: dict[str, Callable[[np.ndarray], np.ndarray]] = {}


def _proportion_lut(model: dict) -> Callable[[np.ndarray], np.ndarray]:
    """Eq. 5.18 solved once on a 33³ CIELAB grid, then trilinear lookups (cached per model)."""
    from scipy.ndimage import map_coordinates

    key = json.dumps([model["log_s"], model["log_a"], model["xi"]])
    if key not in _LUTS:
        log_s, log_a, _, xi, bands = _km_arrays(model)
        lo, hi = np.array([0.0, -128.0, -128.0]), np.array([100.0, 128.0, 128.0])
        axes = [np.linspace(lo[c], hi[c], LUT_STEPS) for c in range(3)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        table = _proportions(grid, log_s, log_a, xi, bands).reshape(*[LUT_STEPS] * 3, -1)

        def lookup(colours: np.ndarray) -> np.ndarray:
            index = (np.clip(colours, lo, hi) - lo) / (hi - lo) * (LUT_STEPS - 1)
            return np.stack(
                [map_coordinates(table[..., j], index.T, order=1) for j in range(table.shape[-1])],
                axis=-1,
            )

        _LUTS[key] = lookup
    return _LUTS[key]


def in_gamut(model: dict, colours: np.ndarray) -> np.ndarray:
    """Whether colours lie inside the convex hull of the chart's colours (§5.5.3)."""
    chart = model["chart"]
    points = np.concatenate(
        [np.array(chart["B"]), np.array(chart["C"]).reshape(-1, 3), np.array(chart["S"])[None]]
    )
    return Delaunay(points).find_simplex(colours) >= 0


def predict_km(model: dict, fg: np.ndarray, bg: np.ndarray, refine: bool = True) -> np.ndarray:
    """Eq. 5.18–5.19; out-of-gamut foregrounds refined by Eq. 5.20–5.21 when ``refine``."""
    log_s, log_a, _, xi, bands = _km_arrays(model)
    shape = fg.shape
    fg, bg = fg.reshape(-1, 3), bg.reshape(-1, 3)
    bulk = len(fg) > BULK_QUERIES
    if bulk:
        lut = _proportion_lut(model)
        m_f, m_b = lut(fg), lut(bg)
    else:
        m_f = _proportions(fg, log_s, log_a, xi, bands)
        m_b = _proportions(bg, log_s, log_a, xi, bands)

    def composite(m_fg, m_bg, s, a, dtype=np.float64, chunk=16384):
        # In chunks: the KM temporaries of a chunk stay in cache (3x faster for 1 M pairs).
        out = np.empty((len(m_fg), 3))
        a_, s_, xi_ = np.exp(a).astype(dtype), np.exp(s).astype(dtype), xi.astype(dtype)
        for i in range(0, len(m_fg), chunk):
            f, b = m_fg[i : i + chunk].astype(dtype), m_bg[i : i + chunk].astype(dtype)
            r_b = layer_reflectance(b @ a_, b @ s_, 1.0, xi_)
            out[i : i + chunk] = bands.Lab(layer_reflectance(f @ a_, f @ s_, 1.0, r_b))
        return out

    # Bulk spectra in float32, as their proportions come from the interpolated table anyway
    # (0.35 s less for 1 M pairs; the Lab moves by < 1e-4).
    out = composite(m_f, m_b, log_s, log_a, np.float32 if bulk else np.float64)
    if refine:
        # Eq. 5.20-5.21 once per distinct out-of-gamut colour; the query's composites use
        # the refined primaries (a background outside the gamut is refined the same way:
        # its spectrum is what a stroke of that colour would have left on the canvas).
        outside_fg, outside_bg = ~in_gamut(model, fg), ~in_gamut(model, bg)
        for colour in np.unique(np.concatenate([fg[outside_fg], bg[outside_bg]]), axis=0):
            s_hat, a_hat, m_q = _refine(model, colour)
            as_fg = np.nonzero(outside_fg & np.all(fg == colour, axis=1))[0]
            as_bg = np.nonzero(outside_bg & ~outside_fg & np.all(bg == colour, axis=1))[0]
            if len(as_fg):
                m_bg = _proportions(bg[as_fg], s_hat, a_hat, xi, bands)
                out[as_fg] = composite(np.broadcast_to(m_q, m_bg.shape), m_bg, s_hat, a_hat)
            if len(as_bg):
                m_fg = _proportions(fg[as_bg], s_hat, a_hat, xi, bands)
                out[as_bg] = composite(m_fg, np.broadcast_to(m_q, m_fg.shape), s_hat, a_hat)
    return out.reshape(shape)


# ---------------------------------------------------------------- registry

PIGMENT_MODELS: dict[str, tuple[Callable[..., dict], Callable[..., np.ndarray]]] = {
    "alpha": (fit_alpha, predict_alpha),
    "rbf": (fit_rbf, predict_rbf),
    "km": (fit_km, predict_km),
}
"""Model name → (fit, predict)."""


def fit(chart: Chart, method: str = "km", **kwargs) -> dict:
    """Train ``method`` on a chart (``km`` needs ``weights=``, the spectral weights)."""
    if method not in PIGMENT_MODELS:
        raise ValueError(f"unknown pigment model {method!r}; choose {', '.join(PIGMENT_MODELS)}")
    return PIGMENT_MODELS[method][0](chart, **kwargs)


def predict(model: dict, fg: np.ndarray, bg: np.ndarray, **kwargs) -> np.ndarray:
    """Composite colour of ``fg`` glazed over ``bg`` (CIELAB, any matching leading shape)."""
    fg, bg = np.broadcast_arrays(np.asarray(fg, float), np.asarray(bg, float))
    shape = fg.shape
    flat = PIGMENT_MODELS[model["method"]][1](
        model, fg.reshape(-1, 3).copy(), bg.reshape(-1, 3).copy(), **kwargs
    )
    return flat.reshape(shape)


__all__ = ["PIGMENT_MODELS", "Chart", "fit", "in_gamut", "predict"]
