"""The interaction region of a smear pair and its eight polylines (dissertation §3.7.3).

- Ω = F ∩ B: B's hidden part under F is the convex hull of the B pixels touching F (the
  two faces where F cuts B; B is locally straight there) and B's band (its centre line
  and width fitted where its edges are seen), intersected with F; then grown into F's
  entry side where background paint shows there (B ends under F, :func:`with_hidden_entry`);
- Ψ: the components of F \\ Ω whose mean u is beyond Ω's (u along F in the direction the
  brush moved — the side the background paint was dragged to);
- Π = Ω ∪ Ψ, outlined by eight polylines between the key points p1…p7 (§3.7.3, case a):
  p5 and p6 where F's spine enters and leaves Ω, p1/p2 and p3/p4 where Ω's entry and exit
  edges meet F's left/right boundary, p7 the end of Ψ on the spine. In this order:
  ``p1→p5, p5→p2, p2→p4, p4→p6, p6→p3, p3→p1`` (Ω's contour) and ``p3→p7, p4→p7`` (Ψ's
  sides); ``p1→p5→p2→p4→p7→p3→p1`` is Π's contour.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage

from pipeline.errors import ContentError

BAND_BIN_PX = 2.0
"""Cross-sections of B along its axis, for :func:`band_model`."""
HULL_SLACK_PX = 3
"""How far B's hull may reach beyond its band model (:func:`overlap_region`)."""
RIM_PX = 3
"""F's antialiased rim over paper reads as a mixture of both paints: not evidence of B."""
MIN_HIDDEN_SHARE = 0.05
"""A piece of B hidden under F's entry side is at least this share of Ω (smaller pieces are
Ω's entry edge drawn a pixel off, not a hidden end)."""
POLYLINE_NAMES = ("p1-p5", "p5-p2", "p2-p4", "p4-p6", "p6-p3", "p3-p1", "p3-p7", "p4-p7")


class RegionError(ContentError):
    """A pair whose interaction region cannot be made out."""


class EmptyCell(Exception):
    """A cell of the pairs sheet without paint: left empty, skipped (not an error)."""


def largest_piece(mask: np.ndarray) -> np.ndarray | None:
    """The largest 4-connected piece of a mask (None when it is empty)."""
    labels, n = ndimage.label(mask)
    if n == 0:
        return None
    return labels == 1 + int(np.argmax(np.bincount(labels.ravel())[1:]))


def pieces_at_least(mask: np.ndarray, min_px: int) -> np.ndarray:
    """The mask without its pieces smaller than ``min_px``."""
    labels, _ = ndimage.label(mask)
    return np.isin(labels, 1 + np.nonzero(np.bincount(labels.ravel())[1:] >= min_px)[0])


def hull_mask(mask: np.ndarray) -> np.ndarray:
    """The filled convex hull of a mask's pixels."""
    ys, xs = np.nonzero(mask)
    hull = cv2.convexHull(np.stack([xs, ys], axis=1).astype(np.int32))
    return cv2.fillPoly(np.zeros(mask.shape, np.uint8), [hull], 1).astype(bool)


def _centre_fit(
    edges: list[tuple[np.ndarray, np.ndarray]], span: float, typical: float
) -> tuple[np.ndarray, float] | None:
    """B's centre line ``s = c(t)`` and width from the seen points of its two side edges.

    Both edges are fitted at once, as ``c(t) ∓ width / 2``: the edge seen longer lends its
    curvature to the other. ``c`` is quadratic when the points span most of B, else a line;
    with one edge seen (≥ 5 points) the width is B's median ``typical``. None when neither is.
    """
    (t_lo, s_lo), (t_hi, s_hi) = edges
    if len(t_lo) < 5 and len(t_hi) < 5:
        return None
    t_all = np.concatenate([t_lo, t_hi])
    side = np.r_[np.full(len(t_lo), -0.5), np.full(len(t_hi), 0.5)]
    basis = np.vander(t_all, 3 if np.ptp(t_all) >= 0.6 * span else 2)
    s_all = np.concatenate([s_lo, s_hi])
    if len(t_lo) < 5 or len(t_hi) < 5:
        return np.linalg.lstsq(basis, s_all - side * typical, rcond=None)[0], typical
    solution = np.linalg.lstsq(np.hstack([basis, side[:, None]]), s_all, rcond=None)[0]
    return solution[:-1], float(solution[-1])


def band_model(background: np.ndarray, distance_to_f: np.ndarray, reach_px: float) -> np.ndarray:
    """B continued under F as a band about its centre line, over B's whole length (its
    ends may lie under F).

    Along B's main axis, per cross-section, the two extreme pixels are points of B's edges
    unless they lie within ``reach_px`` of F (there F cuts B) or in B's round ends. The
    centre line and width are fitted on both edges' points at once (:func:`_centre_fit`).
    The band ends round, as a brush stroke does. Empty when neither edge is seen.
    """
    ys, xs = np.nonzero(background)
    points = np.stack([xs, ys], axis=1).astype(np.float64)
    centre = points.mean(axis=0)
    axis = np.linalg.svd(points - centre, full_matrices=False)[2][0]
    normal = np.array([-axis[1], axis[0]])
    t, s = (points - centre) @ axis, (points - centre) @ normal
    k = np.floor((t - t.min()) / BAND_BIN_PX).astype(int)
    order = np.lexsort((s, k))
    k_sorted = k[order]
    first = order[np.r_[0, np.nonzero(np.diff(k_sorted))[0] + 1]]
    last = order[np.r_[np.nonzero(np.diff(k_sorted))[0], len(order) - 1]]
    free = distance_to_f[ys, xs] > reach_px
    width = s[last] - s[first]
    both = free[first] & free[last]
    if not both.any():
        return np.zeros(background.shape, bool)
    typical = float(np.median(width[both]))
    bin_t = (t[first] + t[last]) / 2
    body = (bin_t - t.min() > 0.5 * typical) & (t.max() - bin_t > 0.5 * typical)  # no ends
    span = float(np.ptp(t))
    seen = [free[e] & body for e in (first, last)]
    fit = _centre_fit(
        [(bin_t[m], s[e][m]) for e, m in zip((first, last), seen, strict=True)], span, typical
    )
    if fit is None:
        return np.zeros(background.shape, bool)
    centre_line, width = fit
    gy, gx = np.mgrid[0 : background.shape[0], 0 : background.shape[1]]
    rel = np.stack([gx, gy], axis=-1) - centre
    pt, ps = rel @ axis, rel @ normal
    # Round ends like a brush's: beyond half a width from B's ends, within that half width
    # of the centre line's end.
    r = typical / 2
    at = np.clip(pt, t.min() + r, max(t.max() - r, t.min() + r))
    return (pt - at) ** 2 + (ps - np.polyval(centre_line, at)) ** 2 <= (width / 2) ** 2


def overlap_region(foreground: np.ndarray, background: np.ndarray, reach_px: float) -> np.ndarray:
    """Ω: F ∩ (the convex hull of B's pixels within ``reach_px`` of F ∪ B's band model).

    The hull spans B's hidden part where B is locally straight and re-emerges whole; the
    band (:func:`band_model`) adds what it misses when B bends or ends under F. The hull
    counts only within :data:`HULL_SLACK_PX` of the band (when there is one): on a bent B it
    would fill the inner side of the bend.

    Raises
    ------
    RegionError
        B does not come near F (the strokes do not overlap).
    """
    distance = ndimage.distance_transform_edt(~foreground)
    near = background & (distance <= reach_px)
    if near.sum() < 10:
        raise RegionError("the strokes do not overlap (no background paint next to the foreground)")
    band = band_model(background, distance, reach_px)
    hull = hull_mask(near)
    if band.any():  # the hull where it keeps to the band: it fills a bent B's inner side
        hull &= ndimage.binary_dilation(band, iterations=HULL_SLACK_PX)
    omega = foreground & (hull | band)
    if omega.sum() < 20:
        raise RegionError(
            "the strokes do not overlap (the foreground does not cross the background)"
        )
    return largest_piece(omega)


def trailing_region(foreground: np.ndarray, omega: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Ψ: components of F \\ Ω whose mean u exceeds Ω's (§3.7.3)."""
    u_omega = float(np.nanmean(u[omega]))
    labels, n = ndimage.label(foreground & ~omega)
    psi = np.zeros_like(omega)
    for k in range(1, n + 1):
        part = labels == k
        if float(np.nanmean(u[part])) > u_omega:
            psi |= part
    return psi


def with_hidden_entry(
    omega: np.ndarray, foreground: np.ndarray, u: np.ndarray, dragged: np.ndarray
) -> np.ndarray:
    """Ω grown into the parts of F before it (in u) that carry background paint.

    F carries B's paint forward only, so paint seen in F before Ω lies on B: it is B's part
    hidden under F where none of B's edges shows (B ends under F's entry side). Seen = the
    paint share, averaged over 1.5 px inside F, at least half its median in Ω, away from F's
    rim (:data:`RIM_PX`, then grown back into it), in pieces touching Ω of at least
    :data:`MIN_HIDDEN_SHARE` of it.

    Parameters
    ----------
    omega, foreground
        Ω and F (bool).
    u
        F's u, oriented along the brush's motion.
    dragged
        Share of background paint per pixel.
    """
    inside = foreground.astype(np.float64)
    smooth = ndimage.gaussian_filter(np.where(foreground, dragged, 0.0), 1.5)
    smooth = smooth / np.maximum(ndimage.gaussian_filter(inside, 1.5), 1e-6)
    seen = smooth >= 0.5 * float(np.median(dragged[omega]))
    before = trailing_region(foreground, omega, 1.0 - u)
    core = ndimage.binary_erosion(foreground, iterations=RIM_PX)
    labels, _ = ndimage.label(seen & before & core)
    touching = np.unique(labels[ndimage.binary_dilation(omega, iterations=2) & (labels > 0)])
    sizes = np.bincount(labels.ravel())
    hidden = np.isin(labels, [k for k in touching if sizes[k] >= MIN_HIDDEN_SHARE * omega.sum()])
    rim = ndimage.binary_dilation(hidden, iterations=RIM_PX) & before & ~core
    return largest_piece(omega | hidden | rim)


@dataclass(frozen=True)
class KeyPoints:
    """p1…p7 (x, y) and the eight polylines between them."""

    points: dict[str, list[float]]
    polylines: dict[str, np.ndarray]


def _runs(flags: np.ndarray) -> list[tuple[int, int, bool]]:
    """Circular runs ``(start, length, value)`` of a boolean sequence (tiny runs merged)."""
    n = len(flags)
    change = np.nonzero(flags != np.roll(flags, 1))[0]
    if len(change) == 0:
        return [(0, n, bool(flags[0]))]
    runs = [
        (int(a), int((b - a) % n or n), bool(flags[a]))
        for a, b in zip(change, np.roll(change, -1), strict=True)
    ]
    while len(runs) > 4 and min(r[1] for r in runs) < 4:
        k = min(range(len(runs)), key=lambda i: runs[i][1])
        _, length, _ = runs.pop(k)
        prev = (k - 1) % len(runs)
        s, ln, v = runs[prev]
        runs[prev] = (s, ln + length, v)
        # Neighbours of the same value now touch: merge them too.
        nxt = (prev + 1) % len(runs)
        if len(runs) > 1 and runs[nxt][2] == runs[prev][2]:
            _, ln2, _ = runs.pop(nxt)
            prev = prev if nxt > prev else prev - 1
            s, ln, v = runs[prev]
            runs[prev] = (s, ln + ln2, v)
    return runs


def _arc(contour: np.ndarray, a: int, b: int) -> np.ndarray:
    """Contour points from index a to b going forward (inclusive)."""
    n = len(contour)
    return contour[[(a + k) % n for k in range(((b - a) % n) + 1)]]


def key_points(
    omega: np.ndarray,
    beside: np.ndarray,
    uv: np.ndarray,
    spine: np.ndarray,
    left: np.ndarray,
    right: np.ndarray,
    u_samples: np.ndarray,
    psi: np.ndarray,
) -> KeyPoints:
    """The seven key points and eight polylines of a crossing (case a of §3.7.3).

    Ω's contour splits into its two sides (next to ``beside``: off F, where B goes on)
    and its entry and exit edges (the rest), told apart by u.

    Raises
    ------
    RegionError
        Ω does not cut F in two (its contour is not two F-boundary runs and two edges).
    """
    contours, _ = cv2.findContours(omega.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    contour = max(contours, key=len).reshape(-1, 2).astype(np.float64)
    outside = cv2.dilate(beside.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    ix = contour.astype(int)
    on_side = outside[ix[:, 1], ix[:, 0]]
    runs = _runs(on_side)
    sides = [r for r in runs if r[2]]
    edges = [r for r in runs if not r[2]]
    if len(sides) != 2 or len(edges) != 2:
        raise RegionError(
            f"the overlap does not cut the foreground in two ({len(sides)} boundary and "
            f"{len(edges)} edge runs on its contour)"
        )
    u = np.nan_to_num(uv[..., 0][ix[:, 1], ix[:, 0]], nan=0.5)
    v = np.nan_to_num(uv[..., 1][ix[:, 1], ix[:, 0]], nan=0.0)

    def run_indices(run):
        return np.array([(run[0] + k) % len(contour) for k in range(run[1])])

    entry, exit_ = sorted(edges, key=lambda r: float(u[run_indices(r)].mean()))
    points = {}
    for name, run in (("entry", entry), ("exit", exit_)):
        idx = run_indices(run)
        mid = idx[int(np.argmin(np.abs(v[idx])))]
        ends = (idx[0], idx[-1])
        left_end = ends[0] if v[ends[0]] > v[ends[1]] else ends[1]
        right_end = ends[1] if left_end == ends[0] else ends[0]
        if name == "entry":
            points.update(p5=mid, p1=left_end, p2=right_end)
        else:
            points.update(p6=mid, p3=left_end, p4=right_end)
    n = len(contour)
    ring = ["p1", "p5", "p2", "p4", "p6", "p3"]
    seen = sorted(ring, key=lambda k: (points[k] - points["p1"]) % n)
    if seen == [ring[0], *ring[:0:-1]]:  # the contour runs the other way round
        contour = contour[::-1]
        points = {k: n - 1 - i for k, i in points.items()}
    elif seen != ring:
        raise RegionError(f"the overlap's key points are out of order ({', '.join(seen)})")
    polylines = {}
    for name in POLYLINE_NAMES[:6]:
        a, b = name.split("-")
        polylines[name] = _arc(contour, points[a], points[b])
    # p7: the spine's last point in Ψ; Ψ's sides follow F's rib ends to it.
    if psi.any():
        sx = np.clip(np.round(spine).astype(int), 0, np.array(psi.shape[::-1]) - 1)
        in_psi = np.nonzero(psi[sx[:, 1], sx[:, 0]])[0]
        last = int(in_psi.max()) if len(in_psi) else len(spine) - 1
    else:
        last = int(np.argmin(np.abs(u_samples - float(u[points["p6"]]))))
    p7 = spine[last]
    xy = {k: contour[i] for k, i in points.items()}
    u3, u4 = float(u[points["p3"]]), float(u[points["p4"]])
    for name, rib, start, u_start in (
        ("p3-p7", left, xy["p3"], u3),
        ("p4-p7", right, xy["p4"], u4),
    ):
        between = (u_samples > u_start) & (np.arange(len(u_samples)) < last)
        polylines[name] = np.vstack([start, rib[between], p7])
    xy["p7"] = p7
    return KeyPoints({k: np.round(v_, 3).tolist() for k, v_ in sorted(xy.items())}, polylines)
