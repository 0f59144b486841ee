"""The §2.5.2 dynamic programme on a synthetic library: what the rules say, measured."""

from __future__ import annotations

import numpy as np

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
