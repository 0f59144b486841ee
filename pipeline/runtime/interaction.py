"""Smears and smudges on the canvas from interaction libraries (dissertation §3.7).

A query stroke that crosses paint already on the canvas has, per crossing, an overlap
region Ω_q (the stroke over existing paint) and behind it, along the stroke's u, a trailing
region Ψ_q. For each crossing the exemplar whose overlap is most alike (its length along
F over F's width, §3.7.2) is warped onto the query through the key points (§3.7.3): its Ω
span ``[u(p5), u(p6)]`` onto the query's Ω span, its Ψ span ``[u(p6), u(p7)]`` onto as much
of the query again as its trailing ratio L_Ψ / L_Ω says, v onto v. The warped operator
gives per pixel

- smear (§3.7.5): the share α of background paint, ``C_p = α C_b + (1 − α) C_f``;
- smudge (§3.7.6): the pigment moved there, laid down in the background colour C_b with
  that alpha, times the warped blending-attenuation mask;

``C_b`` is the canvas colour integrated over the crossing's Ω_q (§3.7.4).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from pipeline.library.reader import Exemplar, Library, LibraryError

GRID_U, GRID_V = 64, 16
"""Resolution of an exemplar's operator resampled on (u, v) of its foreground."""
PAINTED = 0.5
"""Canvas coverage (and stroke coverage) from which a pixel counts as painted."""
MIN_OVERLAP_PX = 20
CLOSING_PX = 3
"""Gaps between a dry brush's bristle marks up to about twice this close into its region."""


@dataclass(frozen=True)
class InteractionOperator:
    """One exemplar's operator on a ``(GRID_U, GRID_V)`` grid over (u, v) of Π.

    ``u_spans`` = (u(p5), u(p6), u(p7)) of the exemplar's foreground; ``grid[i, j]`` is
    the mean operator at ``u = u(p5) + (i + ½) / GRID_U · (u(p7) − u(p5))`` and
    ``v = −1 + (j + ½) · 2 / GRID_V``; ``attenuation`` likewise (ones for smears).
    """

    id: str
    u_spans: tuple[float, float, float]
    shape_ratio: float
    grid: np.ndarray
    attenuation: np.ndarray


def _binned_mean(u: np.ndarray, v: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Mean of ``values`` per (u, v) bin (u, v in [0, 1)); empty bins take the nearest."""
    iu = np.clip((u * GRID_U).astype(int), 0, GRID_U - 1)
    iv = np.clip((v * GRID_V).astype(int), 0, GRID_V - 1)
    flat = iu * GRID_V + iv
    total = np.bincount(flat, values, GRID_U * GRID_V)
    count = np.bincount(flat, minlength=GRID_U * GRID_V)
    grid = (total / np.maximum(count, 1)).reshape(GRID_U, GRID_V)
    empty = (count == 0).reshape(GRID_U, GRID_V)
    if empty.all():
        return np.zeros((GRID_U, GRID_V))
    nearest = ndimage.distance_transform_edt(empty, return_distances=False, return_indices=True)
    return grid[tuple(nearest)]


def length_over_width(spine: np.ndarray, thickness: np.ndarray) -> float:
    """A stroke's length over its median thickness (what :meth:`Interaction.choose` compares)."""
    length = float(np.linalg.norm(np.diff(spine, axis=0), axis=1).sum())
    return length / max(float(np.median(thickness)), 1e-6)


def operator_of(exemplar: Exemplar) -> InteractionOperator:
    """Resample a smear or smudge exemplar's operator on (u, v) of its Π (§3.7.3).

    Raises
    ------
    LibraryError
        The exemplar's key points fall outside its foreground's parameterisation.
    """
    details = exemplar.details
    u, v = exemplar.array("u").astype(np.float64), exemplar.array("v").astype(np.float64)
    spans = []
    for name in ("p5", "p6", "p7"):
        x, y = np.round(details["key_points"][name]).astype(int)
        y, x = min(max(y, 0), u.shape[0] - 1), min(max(x, 0), u.shape[1] - 1)
        spans.append(float(u[y, x]))
    if not np.all(np.isfinite(spans)) or not spans[0] < spans[1] < spans[2]:
        raise LibraryError(
            exemplar.path, f"key points p5, p6, p7 at u {spans} (not increasing)", "re-release"
        )
    pi = (exemplar.array("omega") | exemplar.array("psi")).astype(bool) & np.isfinite(u)
    at_u = (u[pi] - spans[0]) / (spans[2] - spans[0])
    at_v = (np.clip(v[pi], -1, 1) + 1) / 2
    grid = _binned_mean(at_u, at_v, exemplar.operator[pi].astype(np.float64))
    try:
        fade = exemplar.array("attenuation").astype(np.float64)[pi]
        attenuation = _binned_mean(at_u, at_v, fade)
    except KeyError:
        attenuation = np.ones((GRID_U, GRID_V))
    fg = details["foreground"]
    spine = np.asarray(fg["spine"])
    thickness = np.linalg.norm(np.asarray(fg["left"]) - np.asarray(fg["right"]), axis=1)
    ratio = length_over_width(spine, thickness)
    shape_ratio = (spans[1] - spans[0]) * ratio
    return InteractionOperator(exemplar.id, tuple(spans), shape_ratio, grid, attenuation)


@dataclass(frozen=True)
class Crossing:
    """One overlap of a query stroke with the canvas paint: its pixels (stroke-window px),
    u span ``[u_in, u_out]`` of the query, and the integrated background colour C_b."""

    omega: np.ndarray
    u_in: float
    u_out: float
    background_Lab: np.ndarray


def _solid(mask: np.ndarray) -> np.ndarray:
    """A painted mask with the gaps between bristle marks closed (a stroke's region)."""
    return ndimage.binary_fill_holes(ndimage.binary_closing(mask, iterations=CLOSING_PX))


def crossings(stroke_uv: np.ndarray, canvas_coverage: np.ndarray, canvas_Lab) -> list[Crossing]:
    """The query's overlaps with painted canvas (arrays over the stroke's window).

    The query's region is where its (u, v) has |v| ≤ 1; the canvas's, its painted pixels
    with the gaps closed. Overlapping pieces whose u spans meet are one crossing.
    """
    u, v = stroke_uv[..., 0], stroke_uv[..., 1]
    region = np.isfinite(u) & (np.abs(np.nan_to_num(v, nan=2.0)) <= 1.0)
    omega = region & _solid(canvas_coverage >= PAINTED)
    labels, n = ndimage.label(omega)
    spans = []
    for k in range(1, n + 1):
        part = labels == k
        if part.sum() >= MIN_OVERLAP_PX:
            lo, hi = np.percentile(u[part], [1, 99])
            spans.append([float(lo), float(hi), part])
    merged: list[list] = []
    for lo, hi, part in sorted(spans, key=lambda s: s[0]):
        if merged and lo <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], hi)
            merged[-1][2] = merged[-1][2] | part
        else:
            merged.append([lo, hi, part])
    return [
        Crossing(part, lo, hi, canvas_Lab[part & (canvas_coverage >= PAINTED)].mean(axis=0))
        for lo, hi, part in merged
        if hi - lo > 1e-3
    ]


def warp_operator(
    op: InteractionOperator, grid: np.ndarray, u: np.ndarray, v: np.ndarray, crossing: Crossing
) -> np.ndarray:
    """An exemplar grid sampled at query (u, v) through the key points (0 outside Π_q)."""
    e_in, e_out, e_end = op.u_spans
    q_in, q_out = crossing.u_in, crossing.u_out
    q_end = q_out + (q_out - q_in) * (e_end - e_out) / (e_out - e_in)  # L_Ψ / L_Ω kept
    e_u = np.where(
        u <= q_out,
        e_in + (u - q_in) / (q_out - q_in) * (e_out - e_in),
        e_out + (u - q_out) / max(q_end - q_out, 1e-9) * (e_end - e_out),
    )
    at_u = (e_u - e_in) / (e_end - e_in) * GRID_U - 0.5
    at_v = (np.clip(v, -1, 1) + 1) / 2 * GRID_V - 0.5
    inside = np.isfinite(u) & (u >= q_in) & (u <= q_end)
    values = ndimage.map_coordinates(
        grid, [np.nan_to_num(at_u), np.nan_to_num(at_v)], order=1, mode="nearest"
    )
    return np.where(inside, values, 0.0)


class Interaction:
    """A smear or smudge library ready to apply: every exemplar's operator on (u, v)."""

    def __init__(self, library: Library):
        if library.kind not in ("smear", "smudge"):
            raise LibraryError(
                library.path,
                f"a {library.kind!r} library has no interaction operators",
                "open a smear or smudge library",
            )
        self.kind = library.kind
        self.operators = tuple(operator_of(e) for e in library.exemplars)

    def choose(self, crossing: Crossing, length_over_width: float) -> InteractionOperator:
        """The exemplar whose overlap length over width is nearest the crossing's (§3.7.2)."""
        query = (crossing.u_out - crossing.u_in) * length_over_width
        return min(self.operators, key=lambda o: (abs(np.log(o.shape_ratio / query)), o.id))

    def alpha(
        self, stroke_coverage, stroke_uv, canvas_coverage, canvas_Lab, length_over_width: float
    ) -> tuple[np.ndarray, np.ndarray, list[tuple[Crossing, str]]]:
        """Per pixel of the stroke's window: the warped operator (× attenuation for a
        smudge) and the background colour it carries; the crossings and exemplars used."""
        u, v = stroke_uv[..., 0], stroke_uv[..., 1]
        alpha = np.zeros(stroke_coverage.shape)
        colour = np.zeros((*stroke_coverage.shape, 3))
        used = []
        for crossing in crossings(stroke_uv, canvas_coverage, canvas_Lab):
            op = self.choose(crossing, length_over_width)
            a = warp_operator(op, op.grid, u, v, crossing)
            if self.kind == "smudge":
                a = np.clip(a, 0.0, 1.0) * warp_operator(op, op.attenuation, u, v, crossing)
            a = np.clip(a, 0.0, 1.0)
            later = a > alpha  # a later crossing takes over where it carries more
            alpha = np.where(later, a, alpha)
            colour[later] = crossing.background_Lab
            used.append((crossing, op.id))
        return alpha, colour, used
