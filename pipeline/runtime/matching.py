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
is exact; every step is a few ``(K, K, L_min)`` array operations.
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
    n = len(near)
    step = np.where(index.sample[near] + 1 < index.length[near], near + 1, -1)  # successors
    back = np.where(index.sample[near] > 0, near - 1, -1)  # predecessors
    rows = []
    for i in range(n):
        extra = [near[i]]
        if i > 0:
            extra.append(step[i - 1])
        if i + 1 < n:
            extra.append(back[i + 1])
        merged = np.unique(np.concatenate(extra))
        rows.append(merged[merged >= 0])
    width = max(len(r) for r in rows)
    out = np.full((n, width), -1, dtype=np.int64)
    for i, r in enumerate(rows):
        out[i, : len(r)] = r
    return out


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


def _continuations(
    D: np.ndarray,
    prev_flat: np.ndarray,
    prev_valid: np.ndarray,
    flat: np.ndarray,
    sample: np.ndarray,
    w: MatchingWeights,
) -> tuple[np.ndarray, np.ndarray]:
    """``(K, L)`` best continuation cost into each candidate and run length, and from which
    previous candidate (the lowest index on ties, as a dense argmin would pick)."""
    keys = np.where(prev_valid, prev_flat, -1)
    order = np.argsort(keys, kind="stable")
    sorted_keys = keys[order]
    best = np.full(D.shape, np.inf)
    best_p = np.zeros(D.shape, dtype=np.int64)
    for d, cost in ((1, 0.0), (0, w.C_r), (2, w.C_s)):
        target = flat - d
        at = np.minimum(np.searchsorted(sorted_keys, target), len(keys) - 1)
        found = (sorted_keys[at] == target) & (sample - d >= 0)
        p = order[at]
        option = np.where(found[:, None], D[p] + cost, np.inf)
        take = (option < best) | ((option == best) & (p[:, None] < best_p) & found[:, None])
        best = np.where(take, option, best)
        best_p = np.where(take, p[:, None], best_p)
    return best, best_p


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
    ex, smp = index.exemplar[safe], index.sample[safe]
    short = np.array([(w.C_l + (L - r)) ** 2 if r < L else 0.0 for r in range(1, L + 1)])
    D = np.full((K, L), np.inf)
    D[:, 0] = e_f[0] + w.C_e * smp[0]
    back_p = np.zeros((n, K, L), dtype=np.int32)
    back_r = np.zeros((n, K, L), dtype=np.int32)
    run_index = np.arange(L)
    for i in range(1, n):
        p_ex, p_s, q_ex, q_s = ex[i - 1], smp[i - 1], ex[i], smp[i]
        same = p_ex[:, None] == q_ex[None, :]
        delta = q_s[None, :] - p_s[:, None]
        # Continuations (run length r -> min(r + 1, L)) come from at most three candidates
        # of the previous sample: the same exemplar's sample 1 (step), 0 (repeat) or 2 (skip)
        # before; a flat index minus d is that sample when it stays in the exemplar.
        best_cont, best_p = _continuations(D, safe[i - 1], valid[i - 1], safe[i], q_s, w)
        new = np.full((K, L), np.inf)
        arg_p = np.zeros((K, L), dtype=np.int32)
        arg_r = np.zeros((K, L), dtype=np.int32)
        new[:, 1:] = best_cont[:, :-1]
        arg_p[:, 1:], arg_r[:, 1:] = best_p[:, :-1], run_index[None, :-1]
        saturated = best_cont[:, L - 1] < new[:, L - 1]
        new[saturated, L - 1] = best_cont[saturated, L - 1]
        arg_p[saturated, L - 1] = best_p[saturated, L - 1]
        arg_r[saturated, L - 1] = L - 1
        # Jumps: the run ending at p pays the short penalty; the new run starts at length 1.
        ended = D + short[None, :]
        end_r = np.argmin(ended, axis=1)
        end_cost = ended[np.arange(K), end_r]
        pf, qf = safe[i - 1], safe[i]
        pa, pb = index.profile[pf], index.profile[qf]  # RMS profile difference, all pairs
        squared = (pa * pa).sum(1)[:, None] + (pb * pb).sum(1)[None, :] - 2.0 * pa @ pb.T
        appearance = np.sqrt(np.maximum(squared, 0.0) / pa.shape[1])
        jump = (
            w.C_t
            + w.appearance * appearance
            + w.thickness * np.abs(index.thickness[pf][:, None] - index.thickness[qf][None, :])
            + w.curvature * abs(float(query_curvature[i]))
        )
        jump[same & (delta >= 0) & (delta <= 2)] = np.inf  # those are continuations
        through_jump = end_cost[:, None] + jump
        jp = np.argmin(through_jump, axis=0)
        jump_cost = through_jump[jp, np.arange(K)]
        better = jump_cost < new[:, 0]
        new[better, 0] = jump_cost[better]
        arg_p[better, 0] = jp[better]
        arg_r[better, 0] = end_r[jp[better]]
        D = new + e_f[i][:, None]
        back_p[i], back_r[i] = arg_p, arg_r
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
