"""Prediction with fitted pigment models (dissertation §5.5): what the runtime composites
with. Numpy and scipy only.

``PigmentModel(record).predict(fg, bg)`` predicts the colour of foreground ``fg`` glazed
over background ``bg`` (CIELAB, any matching leading shape), ``record`` being a model's
JSON record as :func:`pipeline.pigment.fitting.fit` returns it and a pigment library
releases it.

- ``alpha`` (Eq. 5.4–5.5): per-query refinement when the prediction leaves L* ∈ [0, 100];
- ``rbf`` (Eq. 5.7): the interpolant at the query;
- ``km`` (Eq. 5.18–5.21): the query's proportions (Eq. 5.18) from a table refined by a few
  Gauss–Newton steps, composited by Eq. 5.19; a query colour outside the chart's gamut
  re-optimises the model with the query in it (Eq. 5.20–5.21).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial import Delaunay, cKDTree

from pipeline.pigment.km import layer_reflectance
from pipeline.pigment.objectives import (
    KM_WEIGHTS,
    W_QUERY_ALPHA,
    Chart,
    KMLayout,
    alpha_bounds,
    alpha_residuals,
    inversion_sum_weight,
    km_arrays,
    km_bounds,
    km_residuals,
    solve_batched,
)


def predict_alpha(model: PigmentModel, fg: np.ndarray, bg: np.ndarray) -> np.ndarray:
    """Eq. 5.4, with the Eq. 5.5 refinement for predictions outside L* ∈ [0, 100]."""
    record = model.record
    alpha, S = record["alpha"], np.array(record["chart"]["S"])
    out = bg * (1 - alpha) + fg - (1 - alpha) * S
    bad = np.nonzero((out[..., 0] < 0) | (out[..., 0] > 100))
    if len(bad[0]) == 0:
        return out
    chart = Chart.from_json(record["chart"])
    n = len(chart.B)
    lo, hi = alpha_bounds(n)
    for index in zip(*bad, strict=True):
        q_f, q_b = fg[index], bg[index]

        def residuals(theta, q_f=q_f):
            a, q = theta[0], theta[-3:]
            query = np.sqrt(W_QUERY_ALPHA) * (q_f - a * q - (1 - a) * S)
            return np.concatenate([alpha_residuals(theta[:-3], chart), query])

        x0 = np.concatenate(
            [[alpha], np.ravel(record["beta"]), (q_f - (1 - alpha) * S) / max(alpha, 1e-3)]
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


def predict_rbf(
    model: PigmentModel, fg: np.ndarray, bg: np.ndarray, chunk: int = 65536
) -> np.ndarray:
    """Eq. 5.7 at query points (Q_b, Q_f)."""
    record = model.record
    centres, lam = np.array(record["centres"]), np.array(record["lambda"])
    gamma = np.array(record["gamma"])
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


def _proportions(
    colours: np.ndarray, log_s, log_a, xi, bands, table_steps: int = 21, iterations: int = 12
) -> np.ndarray:
    """Eq. 5.18 for many colours at once: table lookup, then projected Gauss–Newton steps.

    The proportions minimise ``|c − Lab(m)|² + w (1 − Σ m)²``, ``w`` from
    :func:`inversion_sum_weight`.
    """
    k = log_s.shape[0]
    w = inversion_sum_weight(k)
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


def _refine(record: dict, query: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. 5.20–5.21: re-fit σ and m with the query in the objective; ξ fixed."""
    log_s, log_a, m, xi, bands = km_arrays(record)
    chart = Chart.from_json(record["chart"])
    layout = KMLayout(len(chart.B), log_s.shape[0], len(xi))
    lo, hi = km_bounds(layout, extra=layout.k)
    nearest = int(np.argmin(np.linalg.norm(chart.B - query, axis=1)))
    x0 = np.concatenate([log_s.ravel(), log_a.ravel(), m.ravel(), xi, m[nearest]])
    result = solve_batched(
        lambda t: km_residuals(t, chart, layout, bands, KM_WEIGHTS, query, xi), x0, lo, hi, 100
    )
    s_hat, a_hat, _, _ = layout.split(result.x[: layout.size])
    return s_hat, a_hat, result.x[layout.size :]


BULK_QUERIES = 20_000
"""Above this many queries, proportions come from a precomputed Lab → m table."""
LUT_STEPS = 33


def proportion_table(record: dict) -> Callable[[np.ndarray], np.ndarray]:
    """Eq. 5.18 solved once on a 33³ CIELAB grid, then trilinear lookups."""
    from scipy.ndimage import map_coordinates

    log_s, log_a, _, xi, bands = km_arrays(record)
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

    return lookup


def in_gamut(record: dict, colours: np.ndarray) -> np.ndarray:
    """Whether colours lie inside the convex hull of a model's chart colours (§5.5.3)."""
    chart = record["chart"]
    points = np.concatenate(
        [np.array(chart["B"]), np.array(chart["C"]).reshape(-1, 3), np.array(chart["S"])[None]]
    )
    return Delaunay(points).find_simplex(colours) >= 0


def predict_km(
    model: PigmentModel, fg: np.ndarray, bg: np.ndarray, refine: bool = True
) -> np.ndarray:
    """Eq. 5.18–5.19; out-of-gamut foregrounds refined by Eq. 5.20–5.21 when ``refine``."""
    record = model.record
    log_s, log_a, _, xi, bands = km_arrays(record)
    shape = fg.shape
    fg, bg = fg.reshape(-1, 3), bg.reshape(-1, 3)
    bulk = len(fg) > BULK_QUERIES
    if bulk:
        lut = model.proportion_table()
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
        outside_fg, outside_bg = ~in_gamut(record, fg), ~in_gamut(record, bg)
        for colour in np.unique(np.concatenate([fg[outside_fg], bg[outside_bg]]), axis=0):
            s_hat, a_hat, m_q = _refine(record, colour)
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


PREDICTORS: dict[str, Callable[..., np.ndarray]] = {
    "alpha": predict_alpha,
    "rbf": predict_rbf,
    "km": predict_km,
}
"""Model name → its prediction function."""


class PigmentModel:
    """A fitted model's JSON record, with what prediction builds from it once (KM's
    Lab → proportions table, built on the first bulk query)."""

    def __init__(self, record: dict) -> None:
        if not isinstance(record, dict) or record.get("method") not in PREDICTORS:
            method = record.get("method") if isinstance(record, dict) else record
            raise ValueError(f"unknown pigment model {method!r}; choose {', '.join(PREDICTORS)}")
        self.record = record
        self.method = record["method"]
        self._table: Callable[[np.ndarray], np.ndarray] | None = None

    def proportion_table(self) -> Callable[[np.ndarray], np.ndarray]:
        """:func:`proportion_table` of this model, built once."""
        if self._table is None:
            self._table = proportion_table(self.record)
        return self._table

    def predict(self, fg: np.ndarray, bg: np.ndarray, **kwargs) -> np.ndarray:
        """Composite colour of ``fg`` glazed over ``bg`` (CIELAB, matching leading shapes);
        ``refine=False`` skips KM's per-query refinement (Eq. 5.20–5.21)."""
        fg, bg = np.broadcast_arrays(np.asarray(fg, float), np.asarray(bg, float))
        shape = fg.shape
        flat = PREDICTORS[self.method](
            self, fg.reshape(-1, 3).copy(), bg.reshape(-1, 3).copy(), **kwargs
        )
        return flat.reshape(shape)


def predict(model: PigmentModel | dict, fg: np.ndarray, bg: np.ndarray, **kwargs) -> np.ndarray:
    """:meth:`PigmentModel.predict` of a model, or of a record (then nothing is kept
    between calls: hold a :class:`PigmentModel` to reuse KM's table)."""
    model = model if isinstance(model, PigmentModel) else PigmentModel(model)
    return model.predict(fg, bg, **kwargs)
