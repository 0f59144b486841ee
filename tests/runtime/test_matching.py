"""The §2.5.2 dynamic programme on a synthetic library: what the rules say, measured."""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np
import pytest

from pipeline.evaluation.runtime_eval import repeat_stats
from pipeline.library.features import matching_features
from pipeline.runtime.matching import DEFAULT_WEIGHTS, build_index, normalise, optimal_sequence


def _straight(n: int, width: float, bend: float = 0.0) -> tuple[np.ndarray, ...]:
    """Samples 6 px apart along a line (bent by ``bend`` rad per sample), ribs of ``width``."""
    angle = bend * np.arange(n)
    x = np.cumsum(6.0 * np.stack([np.cos(angle), np.sin(angle)], axis=1), axis=0)
    t = np.gradient(x, axis=0)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    normal = np.stack([t[:, 1], -t[:, 0]], axis=1)
    return x, x + normal * width / 2, x - normal * width / 2


def _library(rng: np.random.Generator):
    features, thickness, profiles = [], [], []
    for e in range(8):
        x, left, right = _straight(40 + 3 * e, 30.0 + e, bend=0.004 * (e - 4))
        features.append(matching_features(x, left, right))
        thickness.append(np.linalg.norm(left - right, axis=1))
        profiles.append(rng.uniform(0.2, 0.8, (len(x), 7)))
    return build_index(features, thickness, profiles)


def test_a_long_featureless_query_is_painted_from_many_runs_never_one_sample():
    """A 200-sample straight query of constant width matches every exemplar's interior
    equally: one repeat at most before the run steps on (§2.5.2), no sample painted by
    two segments, and the segments come from several exemplars in runs of consecutive
    samples (a repeat chain or one sample frozen for the whole interior fails all four)."""
    index = _library(np.random.default_rng(3))
    x, left, right = _straight(200, 32.0)
    query = normalise(matching_features(x, left, right), 32.0, DEFAULT_WEIGHTS)
    match = optimal_sequence(index, query, np.zeros(len(x)))
    longest_run, most_uses = repeat_stats(match.flat)
    assert longest_run <= 2 and most_uses <= 2
    assert len({int(match.exemplar[a]) for a, _ in match.segments}) >= 4
    for a, b in match.segments:
        steps = np.diff(match.sample[a : b + 1])
        assert np.all((steps >= 0) & (steps <= 2))  # a run: next, once the same, once a skip
        assert b - a + 1 >= DEFAULT_WEIGHTS.L_min or a == 0 or b == len(x) - 1
    # The first pick starts an exemplar and the last ends one (e_m).
    assert match.sample[0] == 0
    assert match.sample[-1] == index.length[match.flat[-1]] - 1


def test_a_segment_moved_off_used_samples_looks_like_its_neighbours():
    """Six dark exemplars and two light ones of the same shape, and a long straight query
    that needs more than the light ones hold. A jump compares the ribs' lightness
    profiles, and so does the choice of the unused run a segment moves to when it would
    repaint another's samples (``_spread``): the stroke changes tone once, where the
    light runs end; choosing by features alone it went light, dark, light, dark."""
    rng = np.random.default_rng(3)
    features, thickness, profiles = [], [], []
    for e in range(8):
        x, left, right = _straight(40 + 3 * e, 30.0 + e, bend=0.004 * (e - 4))
        features.append(matching_features(x, left, right))
        thickness.append(np.linalg.norm(left - right, axis=1))
        tone = 0.8 if e in (3, 4) else 0.2  # the two straightest are the light ones
        profiles.append(tone + rng.uniform(-0.05, 0.05, (len(x), 7)))
    index = build_index(features, thickness, profiles)
    x, left, right = _straight(200, 32.0)
    query = normalise(matching_features(x, left, right), 32.0, DEFAULT_WEIGHTS)
    match = optimal_sequence(index, query, np.zeros(len(x)))
    tones = [int(match.exemplar[a]) in (3, 4) for a, _ in match.segments]
    changes = sum(a != b for a, b in itertools.pairwise(tones))
    assert len(tones) >= 4 and changes <= 1, tones


def test_thickness_is_matched_by_its_shape_at_any_width():
    """Features compare thickness relative to each stroke's median: a query twice as wide
    as every exemplar gets the same match as one of their width."""
    index = _library(np.random.default_rng(5))
    matches = []
    for width in (32.0, 64.0):
        x, left, right = _straight(90, width, bend=0.01)
        query = normalise(matching_features(x, left, right), width, DEFAULT_WEIGHTS)
        matches.append(optimal_sequence(index, query, np.zeros(len(x))).flat)
    assert np.array_equal(*matches)


def _relax(table: dict, state: tuple[int, int, int], value: float) -> None:
    if value < table.get(state, np.inf):
        table[state] = value


def _reference_cost(index, query, curvature, w) -> float:
    """The least total cost of any sequence, by a dynamic programme over every library
    sample, written from the rules alone (no candidates, no beam): state (sample, run
    length up to L, whether the last move repeated or skipped)."""
    n, N, L = len(query), len(index.features), w.L_min
    e_f = np.linalg.norm(query[:, None, :] - index.features[None, :, :], axis=2)
    seam = np.linalg.norm(index.seam[:, None, :] - index.seam[None, :, :], axis=2)

    def short(length: int) -> float:
        return (w.C_l + L - length) ** 2 if length < L else 0.0

    cost = {(b, 1, 0): e_f[0, b] + w.C_e * index.sample[b] for b in range(N)}
    for i in range(1, n):
        new: dict[tuple[int, int, int], float] = {}
        for (a, length, moved), c in cost.items():
            for b in range(N):
                same = index.exemplar[a] == index.exemplar[b]
                delta = index.sample[b] - index.sample[a]
                longer = min(length + 1, L)
                if same and delta == 1:
                    _relax(new, (b, longer, 0), c + e_f[i, b])
                if same and delta in (0, 2) and not moved:
                    _relax(new, (b, longer, 1), c + (w.C_r if delta == 0 else w.C_s) + e_f[i, b])
                if b != a:
                    jump = w.C_t + w.curvature * abs(curvature[i]) + seam[a, b]
                    _relax(new, (b, 1, 0), c + short(length) + jump + e_f[i, b])
        cost = new
    return min(
        c + short(length) + w.C_e * (index.length[b] - 1 - index.sample[b])
        for (b, length, _), c in cost.items()
    )


def test_the_dynamic_programme_finds_the_least_cost_sequence():
    """With every library sample a candidate (k and beam past the library's size), the
    programme's cost is the least over all sequences, measured against a plain dynamic
    programme written from the rules; and the path it returns costs what it says."""
    rng = np.random.default_rng(11)
    features, thickness, profiles = [], [], []
    for e, n in enumerate((7, 9, 8)):
        x, left, right = _straight(n, 30.0 + 4 * e, bend=0.05 * (e - 1))
        features.append(matching_features(x, left, right))
        thickness.append(np.linalg.norm(left - right, axis=1))
        profiles.append(rng.uniform(0.2, 0.8, (n, 7)))
    # Cheap jumps, queries longer than any exemplar can stretch and shorter than any
    # (C_s < C_e): paths jump, repeat and skip.
    w = replace(DEFAULT_WEIGHTS, L_min=5, C_t=5.0, C_s=2.0, k=24, beam=24, spread=False)
    index = build_index(features, thickness, profiles, w)
    jumps = repeats = skips = 0
    for seed, length in enumerate((20, 5, 24, 6, 22)):
        x, left, right = _straight(length, 34.0, bend=0.03 * (seed - 1.5))
        query = normalise(matching_features(x, left, right), 34.0, w)
        query = query + np.random.default_rng(seed).normal(0.0, 1.5, query.shape)
        curvature = np.random.default_rng(seed).uniform(-0.02, 0.02, len(x))
        match = optimal_sequence(index, query, curvature, w)
        assert match.cost == pytest.approx(_reference_cost(index, query, curvature, w), abs=1e-9)
        assert match.cost == pytest.approx(_path_cost(index, query, curvature, w, match))
        jumps += len(match.segments) - 1
        steps = np.diff(match.sample)
        repeats, skips = repeats + int(np.sum(steps == 0)), skips + int(np.sum(steps == 2))
    assert jumps >= 4 and repeats >= 2 and skips >= 2


def _path_cost(index, query, curvature, w, match) -> float:
    """The cost of the match's own picks and segments under the rules."""
    flat, L = match.flat, w.L_min
    total = sum(float(np.linalg.norm(query[i] - index.features[b])) for i, b in enumerate(flat))
    total += w.C_e * (index.sample[flat[0]] + index.length[flat[-1]] - 1 - index.sample[flat[-1]])
    for a, b in match.segments:
        total += (w.C_l + L - (b - a + 1)) ** 2 if b - a + 1 < L else 0.0
        steps = np.diff(index.sample[flat[a : b + 1]])
        total += w.C_r * np.sum(steps == 0) + w.C_s * np.sum(steps == 2)
        if a > 0:
            seam = np.linalg.norm(index.seam[flat[a - 1]] - index.seam[flat[a]])
            total += w.C_t + w.curvature * abs(curvature[a]) + seam
    return float(total)
