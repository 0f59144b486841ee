"""What fitting and prediction of the pigment models share (dissertation §5.5): the chart,
the objectives of Eq. 5.2–5.3 and 5.13–5.17 (with a query, Eq. 5.20), and the solver.

Numpy and scipy only: the runtime's prediction re-solves these objectives for a colour
outside the chart's gamut (Eq. 5.20–5.21).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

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

    def held_out(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pigment i's composites as queries (§5.6.1): background and foreground colours
        and the true composite of i over every other base, every other base over i, and i
        over i, in that order."""
        others = [j for j in range(len(self.B)) if j != i]
        pairs = [(i, j) for j in others] + [(j, i) for j in others] + [(i, i)]  # (bg, fg)
        bg, fg = (self.B[[p[side] for p in pairs]] for side in (0, 1))
        return bg, fg, np.array([self.C[a, b] for a, b in pairs])

    def to_json(self) -> dict:
        """The chart as a model record holds it (plain lists)."""
        return {"B": self.B.tolist(), "C": self.C.tolist(), "S": self.S.tolist()}

    @classmethod
    def from_json(cls, record: dict) -> Chart:
        """Inverse of :meth:`to_json`."""
        return cls(*(np.array(record[key]) for key in ("B", "C", "S")))


# ---------------------------------------------------------------- alpha (§5.5.1)

W_COMPOSITE = 1.0
W_QUERY_ALPHA = 3.0


def alpha_residuals(theta: np.ndarray, chart: Chart) -> np.ndarray:
    n = len(chart.B)
    alpha, beta = theta[0], theta[1:].reshape(n, 3)
    b = alpha * beta + (1 - alpha) * chart.S
    c = alpha * beta[None, :, :] + (1 - alpha) * b[:, None, :]
    return np.concatenate([(chart.B - b).ravel(), np.sqrt(W_COMPOSITE / n) * (chart.C - c).ravel()])


def alpha_bounds(n: int) -> tuple[np.ndarray, np.ndarray]:
    lo = np.concatenate([[0.0], np.tile([0.0, -200.0, -200.0], n)])
    hi = np.concatenate([[1.0], np.tile([100.0, 200.0, 200.0], n)])
    return lo, hi


KM_WEIGHTS = {
    "w_composite": 1.0,
    "w_sum": 1.5,
    "w_p": 1.0,
    "w_s": 60.0,
    "w_xi": 1.0,
    "w_query": 3.0,
}
"""§5.5.3's weights, except w_p: on log coefficients the dissertation's 60 over-smooths
(measured on the thin N = 8 chart: training ΔE76 1.60 with 60, 0.57 with 1). With four or
more primaries w_sum is :data:`W_SUM_HARD` (:func:`sum_weight`)."""

W_SUM_HARD = 1e4
"""Eq. 5.15's weight with K ≥ 4 primaries: a base pigment's proportions sum to one within
about 10⁻³ (:func:`sum_weight`)."""


def sum_weight(k: int, w: dict = KM_WEIGHTS) -> float:
    """Weight of Eq. 5.15, the proportions' sum to one, in a fit with K primaries.

    Softly held (the dissertation's 1.5), the sum is a scale the fit trades against the
    primaries' coefficients (proportions × c with coefficients ÷ c paint the same chart):
    with K ≥ 4 the fitted sums drifted to 0.81–1.10, and a held-out paint's proportions,
    inverted from its one colour under a prior as weak (:func:`inversion_sum_weight`),
    took another scale. Held to one, fit and inversion share the scale the chart was
    mixed with (docs/stages/charts.md: K = 4 hold-one-out thin 1.06 → 0.45, thick 2.73 →
    2.42 ΔE76). With K ≤ 3 the colour fixes a paint's proportions, the inversion has no
    prior, and the soft weight stays: held hard, a three-primary fit took five times as
    long for no better hold-one-out.
    """
    return W_SUM_HARD if k > 3 else w["w_sum"]


@dataclass(frozen=True)
class KMLayout:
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


def km_residuals(
    theta: np.ndarray,
    chart: Chart,
    layout: KMLayout,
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
        np.sqrt(sum_weight(layout.k, w) / layout.k) * (1 - m.sum(-1)),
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
        prior = np.sqrt(inversion_sum_weight(layout.k))
        parts.append(prior * (1 - m_q.sum(-1, keepdims=True)))
    return np.concatenate(parts, axis=-1)


def solve_batched(fun: Callable, x0: np.ndarray, lo: np.ndarray, hi: np.ndarray, max_nfev: int):
    """Bounded least squares with a forward-difference Jacobian evaluated in one batch."""

    def jac(x):
        step = 1e-6 * np.maximum(1.0, np.abs(x))
        step = np.where(x + step > hi, -step, step)
        probes = x[None, :] + np.diag(step)
        return ((fun(probes) - fun(x)[None, :]) / step[:, None]).T

    return least_squares(fun, x0, jac=jac, bounds=(lo, hi), max_nfev=max_nfev, x_scale="jac")


def km_bounds(layout: KMLayout, extra: int = 0) -> tuple[np.ndarray, np.ndarray]:
    kL = layout.k * layout.L
    lo = np.concatenate([np.full(2 * kL, -12.0), np.zeros(layout.n * layout.k + layout.L + extra)])
    hi = np.concatenate([np.full(2 * kL, 6.0), np.ones(layout.n * layout.k + layout.L + extra)])
    return lo, hi


def km_arrays(model: dict):
    return (
        np.array(model["log_s"]),
        np.array(model["log_a"]),
        np.array(model["m"]),
        np.array(model["xi"]),
        SpectralWeights.from_json(model["bands"]),
    )


def inversion_sum_weight(k: int) -> float:
    """Weight of the sum-to-one prior on a query's proportions (Eq. 5.18, 5.20).

    With K ≥ 4 primaries many proportions give the same colour, and the colour alone picked
    ones far from the chart's (sums near 2 where the fit's were near 1: a K = 4 model that
    reproduced its thick training chart within 0.66 ΔE76 with its fitted proportions
    predicted it 7.4 off). The sum-to-one regulariser the chart's own proportions were
    fitted with (Eq. 5.13, :func:`sum_weight` / K) picks those painted as the chart was.
    With K ≤ 3 the colour fixes the proportions, and the prior is left out: there it only
    biased them (and the bulk table's interpolation drifted twice as far from the per-query
    solve).
    """
    return sum_weight(k) / k if k > 3 else 0.0
