"""Piecewise matching: the optimal sequence of exemplar samples for a query (§2.5.2, §3.6.1).

For every query sample, candidates are its k nearest library samples in feature space
(scipy ``cKDTree``) plus the successors and predecessors of its neighbours' candidates
(so a consecutive run can continue even where it is not among the k nearest). A dynamic
programme then picks one candidate per sample, minimising

- ``e_f``: the feature distance of each pick;
- ``e_s``: ``(C_l + L_min − l)²`` for every segment shorter than ``L_min`` samples;
- ``e_m``: ``C_e`` times how far the first pick is from its exemplar's start and the last
  from its exemplar's end;
- ``e_t``: 0 for a consecutive pick, ``C_r`` for repeating a sample, ``C_s`` for skipping
  one, otherwise a jump: ``C_t`` plus the §3.6.1 transition terms — the appearance
  difference of the two samples' rib profiles, their thickness difference, and the query's
  curvature where the jump happens.

The state is (candidate, current run length up to ``L_min``), so the short-segment penalty
is exact. What does not depend on the costs so far — every step's jump costs and which
previous candidates continue a run — is computed for all steps at once; each step is then
a few ``(K, L_min)`` and ``(K, K)`` array operations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


@dataclass(frozen=True)
class MatchingWeights:
    """§2.5.2's constants (C_l, L_min, C_e, C_r, C_s, C_t) and the §3.6.1 jump terms."""

    C_l: float = 3.0
    L_min: int = 12
    C_e: float = 3.0
    C_r: float = 3.0
    C_s: float = 3.0
    C_t: float = 50.0
    appearance: float = 40.0
    """Per unit of RMS lightness difference (L*/100) of the two samples' rib profiles."""
    thickness: float = 0.5
    """Per px of thickness difference."""
    curvature: float = 200.0
    """Per radian of the query's filtered turning angle at the jump."""
    k: int = 24


DEFAULT_WEIGHTS = MatchingWeights()


@dataclass(frozen=True)
class LibraryIndex:
    """All exemplar samples of a library, flattened, with what the transitions need."""

    features: np.ndarray  # (N, 32)
    exemplar: np.ndarray  # (N,) exemplar number
    sample: np.ndarray  # (N,) sample index within its exemplar
    length: np.ndarray  # (N,) samples in its exemplar
    thickness: np.ndarray  # (N,)
    profile: np.ndarray  # (N, P) lightness across the rib
    tree: cKDTree

    def find(self, exemplar: int, sample: int) -> int:
        """Flat index of (exemplar, sample), or -1 beyond the exemplar's ends."""
        first = np.searchsorted(self.exemplar, exemplar)
        if sample < 0 or first + sample >= len(self.exemplar):
            return -1
        flat = first + sample
        return int(flat) if self.exemplar[flat] == exemplar else -1


def build_index(
    features: list[np.ndarray], thickness: list[np.ndarray], profiles: list[np.ndarray]
) -> LibraryIndex:
    """The index of exemplars given per exemplar (in order)."""
    sizes = [len(f) for f in features]
    exemplar = np.repeat(np.arange(len(sizes)), sizes)
    sample = np.concatenate([np.arange(n) for n in sizes])
    F = np.concatenate(features).astype(np.float64)
    return LibraryIndex(
        F,
        exemplar,
        sample,
        np.repeat(sizes, sizes),
        np.concatenate(thickness),
        np.concatenate(profiles),
        cKDTree(F),
    )


def _candidates(index: LibraryIndex, query_features: np.ndarray, k: int) -> np.ndarray:
    """``(n, K)`` flat candidate indices per query sample (-1 = padding)."""
    k = min(k, len(index.features))
    _, near = index.tree.query(query_features, k=k)
    near = near.reshape(len(query_features), -1)
    step = np.where(index.sample[near] + 1 < index.length[near], near + 1, -1)  # successors
    back = np.where(index.sample[near] > 0, near - 1, -1)  # predecessors
    none = np.full((1, near.shape[1]), -1)
    merged = np.sort(
        np.concatenate([near, np.vstack([none, step[:-1]]), np.vstack([back[1:], none])], axis=1),
        axis=1,
    )
    repeated = np.zeros(merged.shape, bool)
    repeated[:, 1:] = merged[:, 1:] == merged[:, :-1]
    gone = len(index.features)  # sorts after every flat index
    merged = np.sort(np.where(repeated | (merged < 0), gone, merged), axis=1)
    width = int((merged < gone).sum(axis=1).max())
    return np.where(merged[:, :width] < gone, merged[:, :width], -1).astype(np.int64)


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


def _continuation_sources(
    cand: np.ndarray, valid: np.ndarray, sample: np.ndarray, n_library: int
) -> tuple[np.ndarray, np.ndarray]:
    """For each way to continue a run — a step (d = 1), a repeat (0), a skip (2) — which
    candidate of the previous query sample is the same exemplar's sample d before each
    candidate: ``(found, column)``, each ``(3, n, K)`` in that order (row 0 never found).

    A flat index minus d is that sample when it stays in the exemplar; one sorted array of
    ``(row, flat)`` keys over all rows answers every row at once.
    """
    n, K = cand.shape
    stride = n_library + 3
    keys = np.where(valid, np.arange(n)[:, None] * stride + cand, -1).ravel()
    order = np.argsort(keys, kind="stable")
    sorted_keys = keys[order]
    d = np.array([1, 0, 2])[:, None, None]
    target = (np.arange(n)[:, None] - 1) * stride + cand - d
    at = np.minimum(np.searchsorted(sorted_keys, target), len(keys) - 1)
    found = (sorted_keys[at] == target) & valid & (sample - d >= 0)
    found[:, 0] = False
    return found, np.where(found, order[at] % K, 0)


def _jump_costs(
    index: LibraryIndex,
    safe: np.ndarray,
    query_curvature: np.ndarray,
    w: MatchingWeights,
) -> np.ndarray:
    """``(n − 1, K, K)``: row i − 1 the cost of jumping from candidate p of sample i − 1 to
    q of sample i (C_t + the §3.6.1 appearance, thickness and curvature terms); inf where
    that is a continuation (the same exemplar, 0 to 2 samples on)."""
    profile = index.profile[safe]  # (n, K, P)
    norms = (profile * profile).sum(axis=2)
    squared = norms[:-1, :, None] + norms[1:, None, :]
    squared -= 2.0 * np.einsum("ikp,ilp->ikl", profile[:-1], profile[1:])
    appearance = np.sqrt(np.maximum(squared, 0.0) / profile.shape[2])
    thickness = index.thickness[safe]
    ex, smp = index.exemplar[safe], index.sample[safe]
    jump = (
        w.C_t
        + w.appearance * appearance
        + w.thickness * np.abs(thickness[:-1, :, None] - thickness[1:, None, :])
        + w.curvature * np.abs(query_curvature[1:])[:, None, None]
    )
    delta = smp[1:, None, :] - smp[:-1, :, None]
    same = ex[:-1, :, None] == ex[1:, None, :]
    jump[same & (delta >= 0) & (delta <= 2)] = np.inf
    return jump


def optimal_sequence(
    index: LibraryIndex,
    query_features: np.ndarray,
    query_curvature: np.ndarray,
    weights: MatchingWeights = DEFAULT_WEIGHTS,
) -> Match:
    """The §2.5.2 / §3.6.1 optimal sequence by dynamic programming."""
    w = weights
    cand = _candidates(index, query_features, w.k)
    n, K = cand.shape
    L = w.L_min
    valid = cand >= 0
    safe = np.where(valid, cand, 0)
    e_f = np.linalg.norm(index.features[safe] - query_features[:, None, :], axis=2)
    e_f = np.where(valid, e_f, np.inf)
    smp = index.sample[safe]
    short = np.array([(w.C_l + (L - r)) ** 2 if r < L else 0.0 for r in range(1, L + 1)])
    found, column = _continuation_sources(cand, valid, smp, len(index.features))
    found = found[..., None]  # (3, n, K, 1): step, repeat, skip
    way_cost = np.array([0.0, w.C_r, w.C_s])[:, None, None]
    jumps = _jump_costs(index, safe, query_curvature, w)
    D = np.full((K, L), np.inf)
    D[:, 0] = e_f[0] + w.C_e * smp[0]
    back_p = np.zeros((n, K, L), dtype=np.int32)
    back_r = np.zeros((n, K, L), dtype=np.int32)
    back_r[:, :, 1:] = np.arange(L - 1)  # a continued run was one shorter, but at L − 1
    columns = np.arange(K)
    for i in range(1, n):
        # Continuations (run length r -> min(r + 1, L)) come from at most three candidates
        # of the previous sample; the lowest one on ties, as a dense argmin would pick.
        p = column[:, i]
        option = np.where(found[:, i], D[p] + way_cost, np.inf)  # (3, K, L)
        best_cont = option.min(axis=0)
        best_p = np.where(option == best_cont, p[..., None], K).min(axis=0)
        # Jumps: the run ending at p pays the short penalty; the new run starts at length 1.
        ended = D + short[None, :]
        end_r = np.argmin(ended, axis=1)
        through_jump = ended[columns, end_r][:, None] + jumps[i - 1]
        jp = np.argmin(through_jump, axis=0)
        saturated = best_cont[:, L - 1] < best_cont[:, L - 2]  # r = L stays at L
        new = np.empty((K, L))
        new[:, 0] = through_jump[jp, columns]
        new[:, 1:] = best_cont[:, :-1]
        new[:, L - 1] = np.where(saturated, best_cont[:, L - 1], best_cont[:, L - 2])
        arg_p, arg_r = back_p[i], back_r[i]  # filled in place
        arg_p[:, 0], arg_r[:, 0] = jp, end_r[jp]
        arg_p[:, 1:] = best_p[:, :-1]
        arg_p[:, L - 1] = np.where(saturated, best_p[:, L - 1], best_p[:, L - 2])
        arg_r[:, L - 1] = np.where(saturated, L - 1, L - 2)
        D = new + e_f[i][:, None]
    final = D + short[None, :] + w.C_e * (index.length[safe[-1]] - 1 - smp[-1])[:, None]
    q, r = np.unravel_index(int(np.argmin(final)), final.shape)
    cost = float(final[q, r])
    if not np.isfinite(cost):
        raise ValueError("no sequence of library samples matches this query")
    picks = np.empty(n, dtype=np.int64)
    runs = np.empty(n, dtype=np.int64)
    for i in range(n - 1, -1, -1):
        picks[i], runs[i] = q, r
        q, r = back_p[i, q, r], back_r[i, q, r]
    flat = cand[np.arange(n), picks]
    starts = [i for i in range(n) if runs[i] == 0]
    segments = tuple((a, b - 1) for a, b in zip(starts, [*starts[1:], n], strict=True))
    return Match(flat, index.exemplar[flat], index.sample[flat], segments, cost)
