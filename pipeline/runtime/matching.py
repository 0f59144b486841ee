"""Piecewise matching: the optimal sequence of exemplar samples for a query (§2.5.2, §3.6.1).

A dynamic programme picks one library sample per query sample, minimising

- ``e_f``: the feature distance of each pick, on features normalised so that turning
  angle, thickness and end distance all weigh (:func:`normalise`);
- ``e_s``: ``(C_l + L_min − l)²`` for every segment shorter than ``L_min`` samples;
- ``e_m``: ``C_e`` times how far the first pick is from its exemplar's start and the last
  from its exemplar's end;
- ``e_t``: 0 for the next sample of the same exemplar; ``C_r`` for repeating a sample and
  ``C_s`` for skipping one, each allowed once before the run steps on again (§2.5.2:
  ``b_{i+1} = b_i`` only if ``b_i ≠ b_{i−1}``); otherwise a jump, ``C_t`` plus the §3.6.1
  transition terms — the appearance difference of the two samples' rib profiles, their
  relative thickness difference, and the query's turning angle where the jump happens.

The state is (library sample, run length up to ``L_min``, whether the last move repeated or
skipped), so the short-segment and repeat rules are exact. The candidates of a query
sample are its ``k`` nearest library samples in feature space plus the continuations (next,
same, after next) of the ``beam`` best states of the sample before: a chosen run goes on
for as long as it matches, wherever the k-d tree would look.

A segment that paints samples an earlier segment already painted is then moved to the
best unused run of as many samples (:func:`_spread`): one exemplar's interior painted
again and again along a long query is the most visible repetition there is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist

from pipeline.library.features import TAPS

DENSE_DISTANCES = 1 << 22
"""Query × library samples up to which all feature distances are computed at once (for a
library of at most 4096 samples: in a larger one the candidates' are gathered per step,
cheaper than every distance)."""
ANGLE = slice(0, 2 * TAPS + 1)
THICKNESS = slice(2 * TAPS + 1, 2 * (2 * TAPS + 1))
ENDS = slice(2 * (2 * TAPS + 1), None)


@dataclass(frozen=True)
class MatchingWeights:
    """§2.5.2's constants (C_l, L_min, C_e, C_r, C_s, C_t), the §3.6.1 jump terms and the
    feature normalisation."""

    C_l: float = 3.0
    L_min: int = 12
    C_e: float = 3.0
    C_r: float = 3.0
    C_s: float = 3.0
    C_t: float = 50.0
    appearance: float = 40.0
    """Per unit of RMS lightness difference (L*/100) of the two samples' rib profiles."""
    thickness: float = 20.0
    """Per unit of thickness difference relative to each stroke's median."""
    curvature: float = 200.0
    """Per radian of the query's filtered turning angle at the jump."""
    angle_scale: float = 0.05
    """Turning angle (rad per sample) that weighs as much as ``thickness_scale``."""
    thickness_scale: float = 0.15
    """Relative thickness difference that weighs one unit of feature distance per tap."""
    end_scale: float = 0.15
    """End-feature difference that weighs one unit."""
    k: int = 24
    beam: int = 32
    jump_sources: int = 12
    """The cheapest ended runs of the previous sample a jump may come from."""
    spread: bool = True
    """Move a segment that repaints an earlier one's samples to an unused run (texture)."""


DEFAULT_WEIGHTS = MatchingWeights()


def normalise(features: np.ndarray, median_thickness: float, w: MatchingWeights) -> np.ndarray:
    """§3.6.1 features with each group on a comparable scale.

    Turning angles over ``angle_scale``, thicknesses relative to the stroke's own median
    (so a query matches exemplars by the shape of its thickness, at any width) over
    ``thickness_scale``, end features over ``end_scale``; each tap group is divided by the
    square root of its taps, so a whole group off by its scale counts one unit.
    """
    taps = np.sqrt(2 * TAPS + 1)
    out = np.empty_like(features, dtype=np.float64)
    out[:, ANGLE] = features[:, ANGLE] / (w.angle_scale * taps)
    relative = features[:, THICKNESS] / max(median_thickness, 1e-9) - 1.0
    out[:, THICKNESS] = relative / (w.thickness_scale * taps)
    out[:, ENDS] = features[:, ENDS] / (w.end_scale * np.sqrt(features[:, ENDS].shape[1]))
    return out


@dataclass(frozen=True)
class LibraryIndex:
    """All library samples, flattened, with what the transitions need.

    A jump from sample ``a`` to ``b`` costs ``C_t`` plus the distance of their ``seam``
    vectors under ``seam_metric`` (scipy's cdist: ``euclidean``, or ``sqeuclidean`` where
    the cost is a squared difference, as §2.5.2's trajectory jump ``C_p (1 − v'_a·v'_b)``
    of unit velocities scaled by ``sqrt(C_p / 2)``).
    """

    features: np.ndarray  # (N, F) normalised
    exemplar: np.ndarray  # (N,) exemplar (or library stroke) number
    sample: np.ndarray  # (N,) sample index within it
    length: np.ndarray  # (N,) samples in it
    seam: np.ndarray  # (N, P) what a jump compares
    tree: cKDTree
    seam_metric: str = "euclidean"
    basis: np.ndarray | None = None
    """``(F, d)`` principal directions the tree searches in, or None: the full features."""

    def nearest(self, query: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Distances and flat indices of the ``k`` nearest library samples per query row.

        Exact with the full features. With a ``basis``, approximate (as §2.5.2 allows): the
        ``3k`` nearest in the principal subspace, re-ranked by their full distances — a
        k-d tree loses its speed in 32 dimensions, not in 8 (recall 0.98 of the exact 24
        nearest on a pen library: docs/pen.md).
        """
        k = min(k, len(self.features))
        if self.basis is None:
            d, i = self.tree.query(query, k=k)
            return d.reshape(len(query), k), i.reshape(len(query), k)
        pool = min(len(self.features), 3 * k)
        _, i = self.tree.query(query @ self.basis, k=pool)
        i = i.reshape(len(query), pool)
        diff = self.features[i] - query[:, None, :]
        d = np.sqrt(np.einsum("npf,npf->np", diff, diff))
        order = np.argsort(d, axis=1, kind="stable")[:, :k]
        return np.take_along_axis(d, order, 1), np.take_along_axis(i, order, 1)


def index_of(
    features: list[np.ndarray],
    seams: list[np.ndarray],
    seam_metric: str = "euclidean",
    search_dims: int | None = None,
) -> LibraryIndex:
    """The index of sequences (exemplars, pen strokes) given in order, each with its
    features (normalised) and seam vectors per sample; ``search_dims``: search the k
    nearest in that many principal components (:meth:`LibraryIndex.nearest`)."""
    sizes = [len(f) for f in features]
    F = np.concatenate(features).astype(np.float64)
    basis = None
    if search_dims is not None and search_dims < F.shape[1]:
        _, _, vt = np.linalg.svd(F - F.mean(axis=0), full_matrices=False)
        basis = np.ascontiguousarray(vt[:search_dims].T)
    return LibraryIndex(
        F,
        np.repeat(np.arange(len(sizes)), sizes),
        np.concatenate([np.arange(n) for n in sizes]),
        np.repeat(sizes, sizes),
        np.concatenate(seams).astype(np.float64),
        cKDTree(F if basis is None else F @ basis),
        seam_metric,
        basis,
    )


def build_index(
    features: list[np.ndarray],
    thickness: list[np.ndarray],
    profiles: list[np.ndarray],
    weights: MatchingWeights = DEFAULT_WEIGHTS,
) -> LibraryIndex:
    """The §3.6.1 index of stroke exemplars given per exemplar (in order): seams are the
    weighted rib profile and the thickness relative to the exemplar's median."""
    normalised, seams = [], []
    for f, t, profile in zip(features, thickness, profiles, strict=True):
        median = float(np.median(t))
        normalised.append(normalise(f, median, weights))
        seams.append(
            np.concatenate(
                [
                    weights.appearance * profile / np.sqrt(profile.shape[1]),
                    weights.thickness * (t / median)[:, None],
                ],
                axis=1,
            )
        )
    return index_of(normalised, seams)


@dataclass(frozen=True)
class Match:
    """The chosen library sample per query sample, and the segments they form."""

    flat: np.ndarray  # (n,) flat library index per query sample
    exemplar: np.ndarray  # (n,)
    sample: np.ndarray  # (n,)
    segments: tuple[tuple[int, int], ...]  # (first, last) query samples, inclusive
    cost: float

    @property
    def mean_segment_length(self) -> float:
        return float(np.mean([b - a + 1 for a, b in self.segments]))


@dataclass(frozen=True)
class _Step:
    """One query sample's candidates and where each state's best path came from.

    A state is (candidate, run length r − 1 in 0…L−1, flag f: the last move repeated or
    skipped). States (r ≥ 1, f = 0) came by a step from the previous sample's candidate
    ``source[0]`` (from its flag-1 state where ``step_f``); states (r ≥ 1, f = 1) by a
    repeat from ``source[1]`` or, where ``skipped``, a skip from ``source[2]``; both from
    run length r − 1, or r where ``saturated`` (a run longer than L stays at L). States
    (0, 0) of the first k candidates (the k nearest) began a segment: a jump from
    ``jump_from``'s ended state ``jump_state`` (flat (r, f)).
    """

    cand: np.ndarray  # (K,) flat library indices
    source: np.ndarray  # (3, K) index into the previous step's candidates
    step_f: np.ndarray  # (K, L) bool
    skipped: np.ndarray  # (K, L) bool
    saturated: np.ndarray  # (K, 2) bool: for f = 0 and f = 1 at r = L − 1
    jump_from: np.ndarray  # (k,)
    jump_state: np.ndarray  # (k,)


def _smallest(values: np.ndarray, count: int) -> np.ndarray:
    """Indices of the ``count`` smallest values (in no particular order)."""
    if len(values) <= count:
        return np.arange(len(values))
    return np.argpartition(values, count - 1)[:count]


class _Problem:
    """The matching of one query: its features against the index."""

    def __init__(self, index: LibraryIndex, query: np.ndarray, curvature, w: MatchingWeights):
        self.index, self.query, self.w = index, query, w
        self.near = index.nearest(query, w.k)[1]
        self.jump_base = w.C_t + w.curvature * np.abs(curvature)
        # Every query sample's distance to every library sample at once, where that is
        # small enough (one matrix product instead of a gather per step).
        self.distances = None
        if len(query) * len(index.features) <= DENSE_DISTANCES and len(index.features) <= 4096:
            F = index.features
            squared = (F * F).sum(axis=1)[None, :] + (query * query).sum(axis=1)[:, None]
            self.distances = np.sqrt(np.maximum(squared - 2.0 * query @ F.T, 0.0))
        L = w.L_min
        self.short = np.array([(w.C_l + (L - r)) ** 2 if r < L else 0.0 for r in range(1, L + 1)])

    def e_f(self, i: int, cand: np.ndarray) -> np.ndarray:
        """Feature distances of query sample ``i`` to the candidates."""
        if self.distances is not None:
            return self.distances[i, cand]
        diff = self.index.features[cand] - self.query[i]
        return np.sqrt(np.einsum("kf,kf->k", diff, diff))

    def solve(self) -> tuple[np.ndarray, np.ndarray, float]:
        """Picks (flat index) and run lengths per query sample, and the total cost."""
        index, w, L = self.index, self.w, self.w.L_min
        n, N = len(self.query), len(index.features)
        sample, seam = index.sample, index.seam
        cand = first = self.near[0]
        # D has one more row than candidates, all inf: where a source is missing.
        D = np.full((len(cand) + 1, L, 2), np.inf)
        D[:-1, 0, 0] = self.e_f(0, cand) + w.C_e * sample[cand]
        steps: list[_Step] = [None]  # type: ignore[list-item]
        short = np.repeat(self.short, 2)  # per flat (r, f)
        deltas = np.array([1, 0, 2])[:, None]  # a step, a repeat, a skip
        move_cost = np.array([w.C_r, w.C_s])[:, None, None]
        position = np.zeros(N + 2, np.int64)  # a flat index's place among prev, else 0
        for i in range(1, n):
            prev, P = cand, len(cand)
            # The k nearest, and the continuations of the beam's best states (candidates
            # may repeat: equal states, harmless).
            keep = prev[_smallest(D[:P].reshape(P, -1).min(axis=1), w.beam)]
            near = self.near[i]
            cand = np.concatenate(
                [near, keep, np.minimum(keep + 1, N - 1), np.minimum(keep + 2, N - 1)]
            )
            K = len(cand)
            want = cand - deltas  # (3, K); below 0 reads the untouched end of position
            position[prev] = np.arange(P)
            src = position[want]
            position[prev] = 0
            src = np.where((prev[src] == want) & (sample[cand] >= deltas), src, P)
            stepped = D[src[0]]  # (K, L, 2) by old run length
            step_f = stepped[..., 1] < stepped[..., 0]
            once = D[src[1:], :, 0] + move_cost  # (2, K, L): repeat, skip
            skipped = once[1] < once[0]
            moved = np.empty((K, L, 2))  # (min over a size-2 axis is slow in numpy)
            np.minimum(stepped[..., 0], stepped[..., 1], out=moved[..., 0])
            np.minimum(once[0], once[1], out=moved[..., 1])
            new = np.empty((K + 1, L, 2))
            new[K] = np.inf
            new[:K, 1 : L - 1] = moved[:, : L - 2]
            saturated = moved[:, L - 1] < moved[:, L - 2]
            new[:K, L - 1] = np.minimum(moved[:, L - 1], moved[:, L - 2])
            # Jumps into the k nearest from the cheapest ended runs; the pair cost is the
            # distance of the two samples' seam vectors (rib profile and thickness).
            flat_end = D[:P].reshape(P, -1) + short
            end_at = np.argmin(flat_end, axis=1)
            top = _smallest(flat_end[np.arange(P), end_at], w.jump_sources)
            p = prev[top]
            pair = cdist(seam[p], seam[near], index.seam_metric)
            pair += flat_end[top, end_at[top]][:, None]
            pair[p[:, None] == near[None, :]] = np.inf  # a second repeat is no jump
            best = np.argmin(pair, axis=0)
            new[:K, 0] = np.inf
            new[: len(near), 0, 0] = pair[best, np.arange(len(near))] + self.jump_base[i]
            new[:K] += self.e_f(i, cand)[:, None, None]
            D = new
            jump_from = top[best]
            steps.append(_Step(cand, src, step_f, skipped, saturated, jump_from, end_at[jump_from]))
        D = D[:-1]
        final = D + self.short[None, :, None]
        final += (w.C_e * (index.length[cand] - 1 - sample[cand]))[:, None, None]
        q, r, f = (int(v) for v in np.unravel_index(int(np.argmin(final)), final.shape))
        cost = float(final[q, r, f])
        if not np.isfinite(cost):
            raise ValueError("no sequence of library samples matches this query")
        picks = np.empty(n, np.int64)
        runs = np.empty(n, np.int64)
        for i in range(n - 1, 0, -1):
            step = steps[i]
            picks[i], runs[i] = step.cand[q], r
            if r == 0:
                q, (r, f) = int(step.jump_from[q]), divmod(int(step.jump_state[q]), 2)
                continue
            old_r = r if r == L - 1 and step.saturated[q, f] else r - 1
            if f == 0:
                q, f = int(step.source[0, q]), int(step.step_f[q, old_r])
            else:
                q = int(step.source[2 if step.skipped[q, old_r] else 1, q])
                f = 0
            r = old_r
        picks[0], runs[0] = first[q], r
        return picks, runs, cost


def optimal_sequence(
    index: LibraryIndex,
    query_features: np.ndarray,
    query_curvature: np.ndarray,
    weights: MatchingWeights = DEFAULT_WEIGHTS,
) -> Match:
    """The §2.5.2 / §3.6.1 optimal sequence by dynamic programming.

    ``query_features`` are normalised as the index's (:func:`normalise`).
    """
    problem = _Problem(index, query_features, query_curvature, weights)
    flat, runs, cost = problem.solve()
    n = len(flat)
    starts = [i for i in range(n) if runs[i] == 0]
    segments = tuple((a, b - 1) for a, b in zip(starts, [*starts[1:], n], strict=True))
    if weights.spread:
        flat = _spread(index, query_features, flat, segments, weights)
    return Match(flat, index.exemplar[flat], index.sample[flat], segments, cost)


def _spread(
    index: LibraryIndex,
    query: np.ndarray,
    flat: np.ndarray,
    segments: tuple[tuple[int, int], ...],
    w: MatchingWeights,
) -> np.ndarray:
    """Move every segment that paints samples an earlier segment painted to the best
    unused run of as many samples, where there is one.

    A long featureless query (a straight line of constant width) matches one exemplar's
    interior best everywhere; the dynamic programme cannot see that a jump returns to a
    run it has used (its state is one sample), so it paints the same stretch again and
    again. The best unused run is the one with the least summed feature distance along it
    (plus ``C_e`` for a first or last segment's distance from its exemplar's ends).
    """
    N = len(index.features)
    used = np.zeros(N + 1, np.int64)  # prefix counts of used samples come from this
    flat = flat.copy()
    norms = (index.features * index.features).sum(axis=1)
    for a, b in segments:
        length = b - a + 1
        picked = flat[a : b + 1]
        mark = np.zeros(N, bool)
        mark[np.flatnonzero(used[:N])] = True
        if not mark[picked].any() or length > N:
            used[picked] += 1
            continue
        starts = np.arange(N - length + 1)
        ends = starts + length - 1
        prefix = np.concatenate([[0], np.cumsum(mark)])
        free = (prefix[ends + 1] == prefix[starts]) & (
            index.exemplar[starts] == index.exemplar[ends]
        )
        if not free.any():
            used[picked] += 1
            continue
        rows = query[a : b + 1]
        d2 = norms[None, :] + (rows * rows).sum(axis=1)[:, None] - 2.0 * rows @ index.features.T
        distance = np.sqrt(np.maximum(d2, 0.0))  # (length, N)
        along = distance[np.arange(length)[None, :], starts[:, None] + np.arange(length)[None, :]]
        cost = along.sum(axis=1)
        if a == 0:
            cost += w.C_e * index.sample[starts]
        if b == len(flat) - 1:
            cost += w.C_e * (index.length[ends] - 1 - index.sample[ends])
        best = int(np.argmin(np.where(free, cost, np.inf)))
        flat[a : b + 1] = best + np.arange(length)
        used[flat[a : b + 1]] = True
    return flat
