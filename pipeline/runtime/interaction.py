"""Smears and smudges on the canvas from interaction libraries (dissertation §3.7).

A query stroke over paint already on the canvas (the canvas is one flattened raster, §3.7.1)
is binned on its own (u, v). Its **overlap regions** Ω_q are the runs of u where the
painted canvas (bristle gaps closed) occupies enough of the stroke's width: a dip in that
occupancy is a cusp, where one connected overlap is cut in two; runs shorter than a few px
are dropped. Per region:

- **matching** (§3.7.2): the exemplar whose two-channel 50 × 50 feature is nearest (L2) —
  a square oriented along F's direction through Ω, scaled to hold Ω with padding, sampling
  the background under F (channel 1) and around it (channel 2);
- **warping** (§3.7.3): Ω of the exemplar and of the region each have an entry and an
  exit edge, the polylines p1–p5–p2 and p3–p6–p4 — oblique or curved wherever F does not
  cross B square. Both are sampled per v bin; each (t, v) of the exemplar's Π, t running
  0 → 1 across Ω from its entry to its exit at that v and 1 → 2 across Ψ from there to
  u(p7), is mapped to the exemplar pixels there, and the region's (t, v) so onto the
  exemplar's operator, read at its own pixels; the region's Ψ ends
  ``L_Ψ = L_Ω · L_Ψ,e / L_Ω,e`` past its Ω (u spans between p5, p6, p7); v onto v;
- **colour integration** (§3.7.4): ``C_b`` at (u, v) is the mean of the region's painted
  canvas colours at the same v and smaller u, weighted ``1 / (du + ε)``, ε = 0.06;
- **compositing** (§3.7.5, §3.7.6), regions in ascending u: a smear blends
  ``Cⁿ = αₙ C_bⁿ + (1 − αₙ) Cⁿ⁻¹`` from ``C⁰ = C_f``; a smudge (the tool transparent) lays
  each ``C_bⁿ`` onto the canvas with alpha = the warped smudging operator × the warped
  blending-attenuation mask.

Two things a smudge does here beyond §3.7.6. The operator is the moved pigment, negative
where the tool took paint: the dissertation lays ``C_b`` over Ω, which changes nothing
there (C_b is Ω's own colour), so the taken share is lifted off the last paint laid on
the canvas instead, uncovering what lay beneath it (the paper under a single layer), and
the stroke shows the wipe. And the exemplar's trace ends where its
operator falls to the extraction's threshold (≈ 0.1): the deposit fades out over
:data:`SIDE_FADE` at the tool's sides and :data:`END_FADE` at Ψ's far end instead of
stopping at 0.1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from pipeline.library.reader import Exemplar, Library, LibraryError
from pipeline.morphology import fill_holes
from pipeline.runtime.query import REACH

GRID_U, GRID_V = 64, 16
"""Resolution of the map from (t, v) of an exemplar's Π to its pixels."""
QUERY_V_BINS = 16
"""Bins across a query stroke for overlap occupancy and colour integration."""
QUERY_BIN_PX = 2.0
"""Length of a query's u bin along its spine."""
PAINTED = 0.5
"""Canvas coverage from which a pixel counts as painted."""
CLOSING_PX = 3
"""Gaps between a dry brush's bristle marks up to about twice this close into its region."""
OCCUPIED = 0.15
"""An overlap region runs while the paint covers at least this share of the stroke's width."""
MIN_RUN_PX = 6.0
"""Overlap regions shorter than this along the spine are dropped (§3.7.1, §3.7.3)."""
EPSILON = 0.06
"""ε of the colour integration weights ``1 / (du + ε)`` (§3.7.4)."""
FEATURE_PX = 50
"""Side of the matching feature's square (§3.7.2)."""
FEATURE_PADDING = 1.6
"""The square's half side over Ω's largest half extent."""
MIN_EDGE_PX = 4
"""A v bin needs this many of Ω's pixels to place Ω's edges there (else Ω's u span)."""
SIDE_FADE = 0.2
"""Share of a smudging tool's half-width over which what it moves fades to nothing at its
sides."""
IMAGES = ("u", "v", "omega", "psi", "operator", "background", "foreground")
"""The images every smear and smudge exemplar holds, all of one shape (smudges also hold
``attenuation``)."""
END_FADE = 0.1
"""Share of a smudging tool's Ψ over which what it moves fades to nothing at Ψ's far end
(or the path's end, if that comes first)."""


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


def square_feature(
    under: np.ndarray, around: np.ndarray, omega: np.ndarray, direction: np.ndarray
) -> np.ndarray:
    """The §3.7.2 feature: ``under`` and ``around`` (float masks) sampled on a 50 × 50
    square centred on Ω, oriented along ``direction`` (x, y), holding Ω with padding."""
    ys, xs = np.nonzero(omega)
    centre = np.array([xs.mean(), ys.mean()])
    d = direction / max(float(np.linalg.norm(direction)), 1e-9)
    n = np.array([-d[1], d[0]])
    rel = np.stack([xs, ys], axis=1) - centre
    half = FEATURE_PADDING * max(float(np.abs(rel @ d).max()), float(np.abs(rel @ n).max()), 2.0)
    t = (np.arange(FEATURE_PX) + 0.5) / FEATURE_PX * 2 - 1
    along, across = np.meshgrid(t * half, t * half, indexing="ij")
    x = centre[0] + along * d[0] + across * n[0]
    y = centre[1] + along * d[1] + across * n[1]
    return np.stack(
        [
            ndimage.map_coordinates(m.astype(np.float32), [y, x], order=1, cval=0.0)
            for m in (under, around)
        ]
    )


def omega_edges(
    u: np.ndarray, v: np.ndarray, span: tuple[float, float], n_bins: int
) -> tuple[np.ndarray, np.ndarray]:
    """Ω's entry and exit u per v bin (``n_bins`` over [−1, 1]) from its pixels' u, v: the
    2nd and 98th percentiles of u there; ``span`` where a bin holds < :data:`MIN_EDGE_PX`."""
    iv = np.clip(((v + 1) / 2 * n_bins).astype(int), 0, n_bins - 1)
    entry, exit_ = np.full(n_bins, float(span[0])), np.full(n_bins, float(span[1]))
    # Every bin's percentiles from one sort by (bin, u), as np.percentile's "linear" method
    # gives them (a percentile call per bin took three times as long).
    order = np.lexsort((u, iv))
    sorted_u = u[order]
    count = np.bincount(iv, minlength=n_bins)
    first = np.concatenate([[0], np.cumsum(count)[:-1]])
    full = count >= MIN_EDGE_PX
    for edge, q in ((entry, 0.02), (exit_, 0.98)):
        at = q * (count[full] - 1)
        below = np.floor(at).astype(int)
        above = np.minimum(below + 1, count[full] - 1)
        lo, hi = sorted_u[first[full] + below], sorted_u[first[full] + above]
        gamma = at - below  # numpy's lerp, from the nearer end
        edge[full] = np.where(gamma >= 0.5, hi - (hi - lo) * (1 - gamma), lo + (hi - lo) * gamma)
    return entry, exit_


def across_omega(
    u: np.ndarray, v: np.ndarray, entry: np.ndarray, exit_: np.ndarray, end: float
) -> np.ndarray:
    """t of (u, v): 0 → 1 across Ω from its entry to its exit at that v (edges per v bin,
    interpolated between bin centres), 1 → 2 across Ψ from Ω's exit to ``end``."""
    centres = -1.0 + (np.arange(len(entry)) + 0.5) * 2.0 / len(entry)
    a, b = np.interp(v, centres, entry), np.interp(v, centres, exit_)
    b = np.maximum(b, a + 1e-6)
    with np.errstate(invalid="ignore"):  # NaN u off the stroke
        return np.where(u <= b, (u - a) / (b - a), 1.0 + (u - b) / np.maximum(end - b, 1e-6))


@dataclass(frozen=True)
class InteractionOperator:
    """One exemplar ready to warp: its operator image and where in it each (t, v) of Π lies.

    ``u_spans`` = (u(p5), u(p6), u(p7)) of the exemplar's foreground; ``entry`` and ``exit``
    Ω's edges per v bin (:func:`omega_edges`); ``where[:, i, j]`` is the mean (row, column)
    of the exemplar's pixels at ``t = 2 (i + ½) / GRID_U`` (:func:`across_omega`) and
    ``v = −1 + (j + ½) · 2 / GRID_V``: a smooth map, so the operator and the attenuation
    mask (ones for smears) are read at the photo's own pixels, streaks and all, instead of
    averaged into bins; ``feature`` the §3.7.2 matching feature.
    """

    id: str
    u_spans: tuple[float, float, float]
    entry: np.ndarray
    exit: np.ndarray
    where: np.ndarray
    operator: np.ndarray
    attenuation: np.ndarray
    feature: np.ndarray


def _spine_direction(samples: np.ndarray, u: np.ndarray, u_in: float, u_out: float):
    """F's mean direction over ``[u_in, u_out]`` (its samples there, end to end)."""
    inside = np.nonzero((u >= u_in) & (u <= u_out))[0]
    if len(inside) < 2:
        k = int(np.clip(np.searchsorted(u, (u_in + u_out) / 2), 1, len(u) - 1))
        inside = np.array([k - 1, k])
    return samples[inside[-1]] - samples[inside[0]]


def operator_of(exemplar: Exemplar) -> InteractionOperator:
    """Map (t, v) of a smear or smudge exemplar's Π to its pixels (§3.7.3).

    Raises
    ------
    LibraryError
        The exemplar's key points fall outside its foreground's parameterisation, or it
        lacks one of :data:`IMAGES`, or its images are not all of one shape.
    """
    details = exemplar.details
    missing = [n for n in IMAGES if n not in exemplar.array_names]
    if missing:
        raise LibraryError(exemplar.path, f"no {', '.join(missing)} image", "re-release")
    names = [n for n in (*IMAGES, "attenuation") if n in exemplar.array_names]
    shapes = {n: exemplar.array(n).shape for n in names}
    if len(set(shapes.values())) != 1:
        raise LibraryError(exemplar.path, f"images of different shapes {shapes}", "re-release")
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
    omega = exemplar.array("omega").astype(bool) & np.isfinite(u)
    pi = (omega | exemplar.array("psi").astype(bool)) & np.isfinite(u)
    v = np.clip(v, -1, 1)
    entry, exit_ = omega_edges(u[omega], v[omega], spans[:2], GRID_V)
    at_u = across_omega(u[pi], v[pi], entry, exit_, spans[2]) / 2
    at_v = (v[pi] + 1) / 2
    where = np.stack([_binned_mean(at_u, at_v, k.astype(np.float64)) for k in np.nonzero(pi)])
    operator = exemplar.operator.astype(np.float32)
    if "attenuation" in exemplar.array_names:
        attenuation = exemplar.array("attenuation").astype(np.float32)
    else:
        attenuation = np.ones_like(operator)
    fg = details["foreground"]
    direction = _spine_direction(np.asarray(fg["spine"]), np.asarray(fg["u"]), *spans[:2])
    background = exemplar.array("background").astype(bool)
    foreground = exemplar.array("foreground").astype(bool)
    half = np.median(np.linalg.norm(np.asarray(fg["left"]) - np.asarray(fg["right"]), axis=1)) / 2
    near = ndimage.distance_transform_edt(~foreground) <= (REACH - 1.0) * half + 1.0
    feature = square_feature(
        background & foreground, background & ~foreground & near, omega, direction
    )
    return InteractionOperator(
        exemplar.id, tuple(spans), entry, exit_, where, operator, attenuation, feature
    )


@dataclass(frozen=True)
class QueryBins:
    """A query stroke's window binned on its (u, v): bin indices per pixel (−1 off it),
    and the (u, v) binned."""

    iu: np.ndarray
    iv: np.ndarray
    n_u: int
    length_px: float
    u: np.ndarray
    v: np.ndarray

    @property
    def on(self) -> np.ndarray:
        return self.iu >= 0


def query_bins(stroke_uv: np.ndarray, length_px: float) -> QueryBins:
    """Bins of ``QUERY_BIN_PX`` along u and :data:`QUERY_V_BINS` across |v| ≤ 1."""
    u, v = stroke_uv[..., 0], stroke_uv[..., 1]
    n_u = max(8, int(np.ceil(length_px / QUERY_BIN_PX)))
    on = np.isfinite(u) & (np.abs(np.nan_to_num(v, nan=2.0)) <= 1.0)
    iu = np.where(on, np.clip((np.nan_to_num(u) * n_u).astype(int), 0, n_u - 1), -1)
    at_v = ((np.nan_to_num(v) + 1) / 2 * QUERY_V_BINS).astype(int)
    iv = np.where(on, np.clip(at_v, 0, QUERY_V_BINS - 1), -1)
    return QueryBins(iu, iv, n_u, length_px, u, v)


@dataclass(frozen=True)
class Crossing:
    """One overlap region of a query stroke: its pixels (stroke-window px), its u span, its
    entry and exit u per v bin (:func:`omega_edges`), the §3.7.4 integrated background
    colour per (u, v) bin and its matching feature."""

    omega: np.ndarray
    u_in: float
    u_out: float
    entry: np.ndarray
    exit: np.ndarray
    background_Lab: np.ndarray
    feature: np.ndarray


def _runs(flags: np.ndarray) -> list[tuple[int, int]]:
    """``[start, stop)`` of the runs of True."""
    edges = np.diff(np.concatenate([[0], flags.astype(np.int8), [0]]))
    return list(zip(np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0], strict=True))


def integrated_colour(
    bins: QueryBins, painted: np.ndarray, canvas_Lab: np.ndarray, run: tuple[int, int]
) -> np.ndarray:
    """``(n_u, QUERY_V_BINS, 3)`` C_b (§3.7.4) of one region: per bin, its painted canvas
    colours at the same v and smaller (or equal) u, weighted ``1 / (du + ε)``."""
    start, stop = run
    pick = painted & bins.on & (bins.iu >= start) & (bins.iu < stop)
    flat = bins.iu[pick] * QUERY_V_BINS + bins.iv[pick]
    size = bins.n_u * QUERY_V_BINS
    picked = canvas_Lab[pick]
    S = np.stack([np.bincount(flat, picked[:, c], size) for c in range(3)], axis=-1)
    N = np.bincount(flat, minlength=size).astype(np.float64)
    S = S.reshape(bins.n_u, QUERY_V_BINS, 3)[start:stop]
    N = N.reshape(bins.n_u, QUERY_V_BINS)[start:stop]
    du = (np.arange(bins.n_u)[:, None] - np.arange(start, stop)[None, :]) / bins.n_u
    W = np.where(du >= 0, 1.0 / (du + EPSILON), 0.0)  # W[i, k]: the region's bin k feeds i
    weight = W @ N
    colour = np.einsum("ik,kvc->ivc", W, S) / np.maximum(weight, 1e-12)[..., None]
    mean = picked.mean(axis=0)
    return np.where(weight[..., None] > 0, colour, mean)


def crossings(
    bins: QueryBins, canvas_coverage: np.ndarray, canvas_Lab: np.ndarray, spine: np.ndarray
) -> list[Crossing]:
    """The query's overlap regions in ascending u (arrays over the stroke's window).

    The matching feature sees the window only: the query region and ``REACH`` of its
    half-thickness beyond (the exemplars' is cut to the same reach).

    Parameters
    ----------
    spine
        The query's samples (window px), u running from the first to the last.
    """
    length = bins.length_px
    solid = fill_holes(ndimage.binary_closing(canvas_coverage >= PAINTED, iterations=CLOSING_PX))
    present = np.zeros((bins.n_u, QUERY_V_BINS), bool)
    region = np.zeros_like(present)
    present[bins.iu[bins.on & solid], bins.iv[bins.on & solid]] = True
    region[bins.iu[bins.on], bins.iv[bins.on]] = True
    occupancy = present.sum(axis=1) / np.maximum(region.sum(axis=1), 1)
    painted = canvas_coverage >= PAINTED
    u_samples = np.linspace(0.0, 1.0, len(spine))
    found = []
    for start, stop in _runs(occupancy >= OCCUPIED):
        if (stop - start) * length / bins.n_u < MIN_RUN_PX:
            continue
        omega = bins.on & solid & (bins.iu >= start) & (bins.iu < stop)
        if not (omega & painted).any():
            continue
        u_in, u_out = start / bins.n_u, stop / bins.n_u
        direction = _spine_direction(spine, u_samples, u_in, u_out)
        feature = square_feature(solid & bins.on, solid & ~bins.on, omega, direction)
        entry, exit_ = omega_edges(bins.u[omega], bins.v[omega], (u_in, u_out), QUERY_V_BINS)
        found.append(
            Crossing(
                omega,
                u_in,
                u_out,
                entry,
                exit_,
                integrated_colour(bins, painted, canvas_Lab, (start, stop)),
                feature,
            )
        )
    return found


def trailing_end(op: InteractionOperator, crossing: Crossing) -> float:
    """Query u where the warped Ψ ends: ``L_Ψ = L_Ω · L_Ψ,e / L_Ω,e`` past the crossing."""
    e_in, e_out, e_end = op.u_spans
    return crossing.u_out + (crossing.u_out - crossing.u_in) * (e_end - e_out) / (e_out - e_in)


def tool_fade(u: np.ndarray, v: np.ndarray, op: InteractionOperator, crossing: Crossing):
    """1 inside a smudging tool's footprint, falling linearly to 0 over :data:`SIDE_FADE`
    of its half-width at its sides (|v| → 1), and over :data:`END_FADE` of Ψ's length past
    Ψ's end (where the exemplar's trace still holds pigment below the extraction's
    threshold), or before the path's end if the path stops first (the tool lifts there).
    ``u``, ``v``: pixels on the stroke."""
    end = trailing_end(op, crossing)
    fade = END_FADE * max(end - crossing.u_out, 1e-9)
    stop = min(end + fade, 1.0)
    side = np.clip((1.0 - np.abs(v)) / SIDE_FADE, 0.0, 1.0)
    return side * np.clip((stop - u) / fade, 0.0, 1.0)


def warp_operator(
    op: InteractionOperator,
    images: tuple[np.ndarray, ...],
    u: np.ndarray,
    v: np.ndarray,
    crossing: Crossing,
    beyond: float = 0.0,
) -> list[np.ndarray]:
    """Exemplar images (the operator, the attenuation mask) read at the exemplar pixel of
    each query (u, v) through Ω's edges (0 outside Π_q), and up to ``beyond`` of Ψ's length
    past Ψ's end, where they hold their values at Ψ's end."""
    end = trailing_end(op, crossing)
    known = np.nan_to_num(u, nan=-1.0)
    near = (np.abs(np.nan_to_num(v, nan=2.0)) <= 1.0) & (known >= crossing.entry.min())
    # Every pixel with t ≤ 2 + beyond, and a few more (Ω's exit lies past its earliest entry).
    near &= known <= end + beyond * (end - crossing.entry.min())
    t = across_omega(u[near], v[near], crossing.entry, crossing.exit, end)
    inside = (t >= 0.0) & (t <= 2.0 + beyond)
    where = np.flatnonzero(near)[inside]
    at = [t[inside] / 2 * GRID_U - 0.5, (v[near][inside] + 1) / 2 * GRID_V - 0.5]
    pixels = [ndimage.map_coordinates(k, at, order=1, mode="nearest") for k in op.where]
    out = []
    for image in images:
        values = np.zeros(u.shape)
        values.flat[where] = ndimage.map_coordinates(image, pixels, order=1, mode="nearest")
        out.append(values)
    return out


@dataclass(frozen=True)
class Region:
    """One interaction region as the canvas composites it: alpha and C_b per pixel, and for
    a smudge ``taken``, the share of the canvas paint the tool lifts off per pixel."""

    crossing: Crossing
    exemplar: str
    alpha: np.ndarray
    colour: np.ndarray
    taken: np.ndarray | None = None


class Interaction:
    """A smear or smudge library ready to apply: every exemplar's operator and feature."""

    def __init__(self, library: Library):
        if library.kind not in ("smear", "smudge"):
            raise LibraryError(
                library.path,
                f"a {library.kind!r} library has no interaction operators",
                "open a smear or smudge library",
            )
        self.kind, self.path = library.kind, library.path
        self.operators = tuple(operator_of(e) for e in library.exemplars)
        self._features = np.stack([o.feature.ravel() for o in self.operators])

    def choose(self, crossing: Crossing) -> InteractionOperator:
        """The exemplar whose §3.7.2 feature is nearest the crossing's (L2; ties by id)."""
        distance = np.linalg.norm(self._features - crossing.feature.ravel(), axis=1)
        return self.operators[int(np.argmin(distance))]

    def regions(
        self,
        stroke_uv: np.ndarray,
        canvas_coverage: np.ndarray,
        canvas_Lab: np.ndarray,
        spine: np.ndarray,
    ) -> list[Region]:
        """The stroke's interaction regions in ascending u, each with its warped operator
        and integrated background colour; for a smudge the operator's positive part
        (pigment left) is the alpha and its negative part (pigment taken) ``taken``, both
        × the attenuation mask × :func:`tool_fade`."""
        bins = query_bins(stroke_uv, float(np.linalg.norm(np.diff(spine, axis=0), axis=1).sum()))
        u, v = bins.u, bins.v
        out = []
        for crossing in crossings(bins, canvas_coverage, canvas_Lab, spine):
            op = self.choose(crossing)
            taken = None
            if self.kind == "smudge":
                images = (op.operator, op.attenuation)
                moved, fade = warp_operator(op, images, u, v, crossing, beyond=END_FADE)
                inside = fade > 0  # Π_q's pixels: warp_operator leaves 0 elsewhere
                fade[inside] *= tool_fade(u[inside], v[inside], op, crossing)
                alpha = np.clip(moved, 0.0, 1.0) * fade
                taken = np.clip(-moved, 0.0, 1.0) * fade
            else:
                (alpha,) = warp_operator(op, (op.operator,), u, v, crossing)
            colour = np.zeros((*u.shape, 3))
            colour[bins.on] = crossing.background_Lab[bins.iu[bins.on], bins.iv[bins.on]]
            out.append(Region(crossing, op.id, np.clip(alpha, 0.0, 1.0), colour, taken))
        return out
