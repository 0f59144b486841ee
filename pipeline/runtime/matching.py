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
from functools import cached_property

import numpy as np
from scipy.spatial import cKDTree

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
    spread: bool = True
    """Move a segment that repaints an earlier one's samples to an unused run (texture)."""

    def __post_init__(self):
        if self.L_min < 2:
            raise ValueError(f"L_min is at least 2 samples, not {self.L_min}")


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
    vectors under ``seam_metric`` (``euclidean``, or ``sqeuclidean`` where the cost is a
    squared difference, as §2.5.2's trajectory jump ``C_p (1 − v'_a·v'_b)``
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

    @cached_property
    def ahead(self) -> np.ndarray:
        """``(3, N)``: each sample, the next and the one after next on its sequence (the
        last sample stands in past the end: an equal candidate, harmless)."""
        every, last = np.arange(len(self.sample)), len(self.sample) - 1
        return np.stack([every, np.minimum(every + 1, last), np.minimum(every + 2, last)])

    @cached_property
    def behind(self) -> np.ndarray:
        """``(3, N)``: the sample a step, a repeat and a skip come from; N where none does."""
        every, N = np.arange(len(self.sample)), len(self.sample)
        return np.stack(
            [
                np.where(self.sample >= 1, every - 1, N),
                every,
                np.where(self.sample >= 2, every - 2, N),
            ]
        )

    @cached_property
    def lifted_features(self) -> np.ndarray:
        """``(N, F + 2)`` rows ``(−2f, |f|², 1)``: their product with a query's lifted
        ``(q, 1, |q|²)`` is the squared feature distance (one product per candidate set)."""
        return _lifted_left(self.features)

    @cached_property
    def lifted_seam(self) -> np.ndarray:
        """``(N, P + 2)`` rows ``(−2s, |s|², 1)`` of the seam vectors, as
        :attr:`lifted_features`."""
        return _lifted_left(self.seam)


def _lifted_left(rows: np.ndarray) -> np.ndarray:
    """``(−2x, |x|², 1)`` per row: times :func:`_lifted_right`'s ``(y, 1, |y|²)`` it is
    ``|x − y|²``."""
    squared = (rows * rows).sum(axis=1, keepdims=True)
    return np.concatenate([-2.0 * rows, squared, np.ones_like(squared)], axis=1)


def _lifted_right(rows: np.ndarray) -> np.ndarray:
    """``(y, 1, |y|²)`` per row (:func:`_lifted_left`)."""
    squared = (rows * rows).sum(axis=-1, keepdims=True)
    return np.concatenate([rows, np.ones_like(squared), squared], axis=-1)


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
        cKDTree(F if basis is None else F @ basis, leafsize=32),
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


class _Problem:
    """The matching of one query: its features against the index.

    The cost table of a query sample is ``(2, L, K + 1)``: flag f (the last move repeated
    or skipped), run length r − 1 in 0…L−1 (a run longer than L stays at L), candidate;
    column K is always inf and stands for a source that is not among the candidates. Every
    step has K = k + 3 · beam candidates: the k nearest library samples, then the beam's
    best candidates of the sample before, their next samples and the samples after next.
    Only the tables are kept; the backtrack recomputes which move reached each state.
    """

    def __init__(self, index: LibraryIndex, query: np.ndarray, curvature, w: MatchingWeights):
        self.index, self.query, self.w = index, query, w
        N, L = len(index.features), w.L_min
        self.near_distance, self.near = index.nearest(query, w.k)
        self.k = self.near.shape[1]
        self.K = self.k + 3 * w.beam
        self.jump_base = w.C_t + w.curvature * np.abs(curvature)
        # Jumps compare seam vectors, a candidate's features the query's: both as one
        # product of lifted rows (:func:`_lifted_left`).
        self.near_seam = np.ascontiguousarray(
            _lifted_right(index.seam[self.near]).transpose(0, 2, 1)
        )  # (n, P + 2, k)
        self.lifted_query = _lifted_right(query)
        # Every query sample's distance to every library sample at once, where that is
        # small enough (one matrix product instead of a gather per step).
        self.distances = None
        if len(query) * N <= DENSE_DISTANCES and N <= 4096:
            squared = self.lifted_query @ index.lifted_features.T
            self.distances = np.sqrt(np.maximum(squared, 0.0))
        short = [(w.C_l + (L - r)) ** 2 if r < L else 0.0 for r in range(1, L + 1)]
        self.short_state = np.tile(short, 2)[:, None]  # e_s per flat (f, r)
        self.move_cost = np.array([w.C_r, w.C_s])[:, None]

    def e_f(self, i: int, cand: np.ndarray, continued: np.ndarray) -> np.ndarray:
        """Feature distances of query sample ``i`` to its candidates ``cand``: the k nearest
        (whose distances the search gave), then ``continued``."""
        if self.distances is not None:
            return self.distances[i, cand]
        lifted = self.index.lifted_features[continued] @ self.lifted_query[i]
        return np.concatenate([self.near_distance[i], np.sqrt(np.maximum(lifted, 0.0))])

    def _ends(self, D: np.ndarray) -> np.ndarray:
        """``(2L, K)`` each state's cost with its run ended there (``e_s``)."""
        return D.reshape(2 * self.w.L_min, self.K + 1)[:, : self.K] + self.short_state

    def _jumps(self, i: int, prev: np.ndarray, end: np.ndarray) -> np.ndarray:
        """``(K, k)`` cost of a jump from the run of each candidate ``prev`` of the sample
        before, ended there at cost ``end``, into each of query sample ``i``'s k nearest:
        the run's cost and the distance of the two samples' seam vectors; a sample jumping
        to itself would be a second repeat."""
        pair = self.index.lifted_seam[prev] @ self.near_seam[i]
        if self.index.seam_metric == "euclidean":
            np.sqrt(np.maximum(pair, 0.0, out=pair), out=pair)
        pair += end[:, None]
        pair[prev[:, None] == self.near[i][None, :]] = np.inf
        return pair

    def solve(self) -> tuple[np.ndarray, np.ndarray, float]:
        """Picks (flat index) and run lengths per query sample, and the total cost."""
        index, w, L, k, K = self.index, self.w, self.w.L_min, self.k, self.K
        n, N = len(self.query), len(index.features)
        cand = np.concatenate([self.near[0], np.full(K - k, self.near[0, 0])])
        D = np.full((2, L, K + 1), np.inf)
        D[0, 0, :k] = self.near_distance[0] + w.C_e * index.sample[self.near[0]]
        # position[flat] is the flat sample's column among the previous candidates, K
        # where it is not one; a sample there twice takes its first column (a k-nearest
        # copy also holds the jump into it).
        position = np.full(N + 1, K)
        backwards = np.arange(K)[::-1]
        tables, cands, sources = [D], [cand], [None]
        for i in range(1, n):
            prev = cand
            best = D.reshape(2 * L, K + 1).min(axis=0)[:K]
            keep = prev[best.argpartition(w.beam - 1)[: w.beam]]
            continued = index.ahead[:, keep].ravel()
            cand = np.concatenate([self.near[i], continued])
            position[prev[::-1]] = backwards
            src = position[index.behind[:, cand]]  # (3, K): step, repeat, skip
            position[prev] = K
            new = np.full((2, L, K + 1), np.inf)
            stepped = np.minimum(D[0], D[1])
            stepped[L - 2] = np.minimum(stepped[L - 2], stepped[L - 1])
            new[0, 1:, :K] = stepped[: L - 1][:, src[0]]
            once = D[0, : L - 1].copy()
            once[L - 2] = np.minimum(once[L - 2], D[0, L - 1])
            moved = once[:, src[1:]] + self.move_cost  # (L − 1, 2, K)
            np.minimum(moved[:, 0], moved[:, 1], out=new[1, 1:, :K])
            jumps = self._jumps(i, prev, self._ends(D).min(axis=0))
            new[0, 0, :k] = jumps.min(axis=0) + self.jump_base[i]
            new[:, :, :K] += self.e_f(i, cand, continued)
            D = new
            tables.append(D)
            cands.append(cand)
            sources.append(src)
        final = self._ends(D) + w.C_e * (index.length[cand] - 1 - index.sample[cand])
        state, q = (int(v) for v in np.unravel_index(int(np.argmin(final)), final.shape))
        f, r, cost = state // L, state % L, float(final[state, q])
        if not np.isfinite(cost):
            raise ValueError("no sequence of library samples matches this query")
        picks = np.empty(n, np.int64)
        runs = np.empty(n, np.int64)
        for i in range(n - 1, 0, -1):
            picks[i], runs[i] = cands[i][q], r
            f, r, q = self._came_from(i, f, r, q, tables[i - 1], cands[i - 1], sources[i])
        picks[0], runs[0] = cands[0][q], r
        return picks, runs, cost

    def _came_from(self, i, f, r, q, D, prev, src) -> tuple[int, int, int]:
        """The state of query sample ``i − 1`` the best path to state (f, r, q) of sample
        ``i`` came from, found by recomputing the moves that reach it."""
        L = self.w.L_min
        if r == 0:
            end = self._ends(D)
            t = int(np.argmin(self._jumps(i, prev, end.min(axis=0))[:, q]))
            state = int(np.argmin(end[:, t]))
            return state // L, state % L, t
        olds = (r - 1, L - 1) if r == L - 1 else (r - 1,)
        if f == 0:
            s = int(src[0, q])
            options = [(float(D[g, o, s]), g, o, s) for o in olds for g in (0, 1)]
        else:
            options = [
                (float(D[0, o, int(src[m, q])]) + cost, 0, o, int(src[m, q]))
                for o in olds
                for m, cost in ((1, self.w.C_r), (2, self.w.C_s))
            ]
        _, g, o, s = min(options)
        return g, o, s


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


def _seam_distance(index: LibraryIndex, i, j) -> np.ndarray:
    """The seam term of a jump from samples ``i`` to ``j`` (what it costs beyond ``C_t`` and
    the query's turning there; either may be an array)."""
    d2 = ((index.seam[i] - index.seam[j]) ** 2).sum(axis=-1)
    return d2 if index.seam_metric == "sqeuclidean" else np.sqrt(d2)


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
    again. The best unused run is the one with the least summed feature distance along it,
    plus what its jumps cost beyond ``C_t`` (the distance of its first sample's seam vector
    from the previous segment's last, of its last from the next segment's first: a run
    that looks like its neighbours where it meets them), plus ``C_e`` for a first or last
    segment's distance from its exemplar's ends.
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
        if a > 0:
            cost += _seam_distance(index, flat[a - 1], starts)
        if b < len(flat) - 1:
            cost += _seam_distance(index, ends, flat[b + 1])
        if a == 0:
            cost += w.C_e * index.sample[starts]
        if b == len(flat) - 1:
            cost += w.C_e * (index.length[ends] - 1 - index.sample[ends])
        best = int(np.argmin(np.where(free, cost, np.inf)))
        flat[a : b + 1] = best + np.arange(length)
        used[flat[a : b + 1]] = True
    return flat
