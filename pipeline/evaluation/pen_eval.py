"""``python -m pipeline eval pen``: HelpingHand against simulated artists (§2.3.1, §2.7.1).

The sample artists (``params.yaml: sample_pen``) each draw their pages; each artist's
library is built as the pen stage builds it. Then:

- **correlation analysis** (§2.3.1): patches of 2n + 1 samples (n = 12) with the feature
  "unit tangents of the patch + x⁻, x⁺"; each patch's nearest patch from another stroke
  (or another library), pairs farther than the mean patch distance rejected; Pearson r
  per pose attribute, aggregated through Fisher's z. ``library_similar_r`` against
  ``library_random_r`` (random pairs); the artist × artist matrix;
- **pose synthesis** (§2.7.1, Fig. 2.10): each artist's library applied to every other
  artist's strokes by closest, average and optimal selection; ``synthesised_vs_library_r``
  (the synthesis's patches against the library's similar ones) and
  ``synthesised_vs_query_truth_r`` (against the query's own recorded pose);
- **trajectory stylisation** (§2.6.1): the other artists' strokes made shaky, stylised with
  each library; anchor distances from the query and curvature statistics (mean and 90th
  percentile of |turning angle|, mean |change of turning angle|, per sample) of output,
  query and library.
"""

from __future__ import annotations

from itertools import pairwise

import numpy as np
from scipy.spatial import cKDTree

from pipeline.library.features import end_features
from pipeline.library.pen_features import resample
from pipeline.library.reader import PenStrokes

PATCH_N = 12
NEIGHBOURS = 40
"""Nearest patches looked at for one from another stroke."""
RANDOM_PAIRS = 4000
QUERY_STRIDE = 3
"""Every third patch centre of a stroke is a query patch (neighbours overlap anyway)."""
SHAKE_PX = 1.5


def stroke_bounds(offsets: np.ndarray) -> list[tuple[int, int]]:
    return [(int(a), int(b)) for a, b in pairwise(offsets)]


def patches(
    positions: np.ndarray, offsets: np.ndarray, stride: int = 1
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Patch features, centre rows and stroke numbers of every full patch (§2.3.1)."""
    n = PATCH_N
    features, centres, stroke = [], [], []
    for k, (a, b) in enumerate(stroke_bounds(offsets)):
        if b - a < 2 * n + 1:
            continue
        p = positions[a:b]
        v = np.diff(p, axis=0, prepend=p[:1])
        v[0] = v[1]
        t = v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)
        ends = end_features(p)
        for i in range(n, b - a - n, stride):
            features.append(np.concatenate([t[i - n : i + n + 1].ravel(), ends[i]]))
            centres.append(a + i)
            stroke.append(k)
    return np.array(features), np.array(centres, np.int64), np.array(stroke, np.int64)


def _windows(pose: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """``(P, 2n + 1, 4)`` pose around each centre."""
    return pose[centres[:, None] + np.arange(-PATCH_N, PATCH_N + 1)[None, :]]


def fisher_r(a: np.ndarray, b: np.ndarray) -> float:
    """Pearson r per pair and attribute of ``(P, 2n + 1, D)`` windows, averaged through
    Fisher's z (attributes constant over a window are left out), back as r."""
    a = a - a.mean(axis=1, keepdims=True)
    b = b - b.mean(axis=1, keepdims=True)
    den = np.sqrt((a * a).sum(axis=1) * (b * b).sum(axis=1))
    ok = den > 1e-9
    r = (a * b).sum(axis=1)[ok] / den[ok]
    if not len(r):
        return float("nan")
    return float(np.tanh(np.mean(np.arctanh(np.clip(r, -0.999, 0.999)))))


def similar_r(
    query: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    library: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    same: bool,
    rng: np.random.Generator,
) -> float:
    """r between query patches' pose and their nearest library patches' (§2.3.1).

    ``query`` and ``library`` are (patch features, centres, strokes, pose); ``same``: one
    stroke set, so a patch's partner comes from another stroke.
    """
    qf, qc, qs, qpose = query
    lf, lc, ls, lpose = library
    k = min(NEIGHBOURS, len(lf))
    distance, near = cKDTree(lf).query(qf, k=k)
    distance, near = distance.reshape(len(qf), k), near.reshape(len(qf), k)
    usable = ls[near] != qs[:, None] if same else np.ones_like(near, bool)
    first = np.argmax(usable, axis=1)
    found = usable[np.arange(len(qf)), first]
    d = distance[np.arange(len(qf)), first]
    pick = near[np.arange(len(qf)), first]
    # The threshold: the mean feature distance over (randomly sampled) pairs of patches.
    i = rng.integers(0, len(qf), RANDOM_PAIRS)
    j = rng.integers(0, len(lf), RANDOM_PAIRS)
    threshold = float(np.linalg.norm(qf[i] - lf[j], axis=1).mean())
    keep = found & (d <= threshold)
    return fisher_r(_windows(qpose, qc[keep]), _windows(lpose, lc[pick[keep]]))


def random_r(data, rng: np.random.Generator) -> float:
    """r between random pairs of patches from different strokes."""
    _, centres, stroke, pose = data
    i = rng.integers(0, len(centres), RANDOM_PAIRS)
    j = rng.integers(0, len(centres), RANDOM_PAIRS)
    keep = stroke[i] != stroke[j]
    return fisher_r(_windows(pose, centres[i[keep]]), _windows(pose, centres[j[keep]]))


def _patch_data(positions, offsets, pose, stride):
    f, c, s = patches(positions, offsets, stride)
    return f, c, s, pose


def end_pressure(pose: np.ndarray, offsets: np.ndarray) -> float:
    """Mean pressure of the first and last sample of every stroke (a pen touches down and
    lifts off lightly)."""
    ends = np.concatenate([offsets[:-1], offsets[1:] - 1])
    return float(pose[ends, 0].mean())


def curvature_statistics(positions: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Mean and 90th percentile of |turning angle| and mean |its change| per sample
    (degrees), over all strokes."""
    turns, changes = [], []
    for a, b in stroke_bounds(offsets):
        v = np.diff(positions[a:b], axis=0)
        heading = np.unwrap(np.arctan2(v[:, 1], v[:, 0]))
        turn = np.rad2deg(np.diff(heading))
        turns.append(np.abs(turn))
        changes.append(np.abs(np.diff(turn)))
    t, c = np.concatenate(turns), np.concatenate(changes)
    return np.array([t.mean(), np.percentile(t, 90), c.mean()])


def _concatenated(strokes: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    offsets = np.concatenate([[0], np.cumsum([len(s) for s in strokes])])
    return np.concatenate(strokes), offsets


def _shaky(positions: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A tentative redraw of a stroke: a slow wobble plus jitter."""
    n = len(positions)
    wobble = np.cumsum(rng.normal(0, SHAKE_PX * 0.25, (n, 2)), axis=0)
    wobble -= np.linspace(0, 1, n)[:, None] * wobble[-1]  # ends stay where they were
    return positions + wobble + rng.normal(0, SHAKE_PX * 0.5, (n, 2))


def evaluate_pen(sample_pen: dict, pen: dict, max_queries: int = 60) -> dict:
    """Every measure of the module docstring for the sample artists.

    ``max_queries`` strokes of each other artist are synthesised per library (the first
    ones of the pangram page, so every run measures the same strokes).
    """
    from pipeline.formats.pen import parse_recording
    from pipeline.pen.strokes import library_strokes
    from pipeline.runtime.hand import METHODS, Hand, anchor_points
    from pipeline.simulate.pen import sample_recordings

    rng = np.random.default_rng(0)
    spacing = float(pen["spacing_px"])
    names = list(sample_pen["artists"])
    libraries: dict[str, PenStrokes] = {}
    for name, (_, pages) in sample_recordings(sample_pen).items():
        recordings = [parse_recording(r, f"{name}/{page}") for page, r in pages.items()]
        strokes = library_strokes(recordings, spacing, int(pen["min_samples"]))
        libraries[name] = strokes.pen_strokes()
    data = {
        n: _patch_data(lib.positions, lib.offsets, lib.pose, QUERY_STRIDE)
        for n, lib in libraries.items()
    }
    result: dict = {"artists": {}, "matrix": {}, "n": PATCH_N}
    for name, lib in libraries.items():
        result["artists"][name] = {
            "strokes": len(lib.offsets) - 1,
            "samples": len(lib.positions),
            "library_similar_r": similar_r(data[name], data[name], True, rng),
            "library_random_r": random_r(data[name], rng),
        }
    for a in names:
        result["matrix"][a] = {
            b: result["artists"][a]["library_similar_r"]
            if a == b
            else similar_r(data[a], data[b], False, rng)
            for b in names
        }
    synthesis, stylisation = {}, {}
    for a in names:
        hand = Hand(libraries[a])
        library_stats = curvature_statistics(libraries[a].positions, libraries[a].offsets)
        for b in names:
            if a == b:
                continue
            query = libraries[b]
            bounds = stroke_bounds(query.offsets)[:max_queries]
            positions = [query.positions[s:e] for s, e in bounds]
            truth = np.concatenate([query.pose[s:e] for s, e in bounds])
            P, offsets = _concatenated(positions)
            entry = {}
            for method in METHODS:
                pose = np.concatenate([hand.sample_pose(p, method) for p in positions])
                synthesised = _patch_data(P, offsets, pose, 1)
                entry[f"synthesised_vs_library_r_{method}"] = similar_r(
                    synthesised, data[a], False, rng
                )
                entry[f"synthesised_vs_query_truth_r_{method}"] = fisher_r(
                    _windows(pose, synthesised[1]), _windows(truth, synthesised[1])
                )
                entry[f"end_pressure_{method}"] = end_pressure(pose, offsets)
            synthesis[f"{a}<-{b}"] = entry
            shaky = [_shaky(p, rng) for p in positions]
            outputs, resampled_queries, anchor_error = [], [], 0.0
            for s in shaky:
                resampled, _ = resample(s, hand.spacing)
                resampled_queries.append(resampled)
                out = hand.stylize(s)
                anchors = anchor_points(resampled, hand.weights, hand.spacing)
                anchor_error = max(
                    anchor_error,
                    float(np.linalg.norm(out[anchors] - resampled[anchors], axis=1).max()),
                )
                outputs.append(out)
            out_stats = curvature_statistics(*_concatenated(outputs))
            query_stats = curvature_statistics(*_concatenated(resampled_queries))
            scale = np.maximum(library_stats, 1e-9)
            stylisation[f"{a}<-{b}"] = {
                "anchor_max_px": anchor_error,
                "curvature_output": out_stats.round(3).tolist(),
                "curvature_query": query_stats.round(3).tolist(),
                "curvature_library": library_stats.round(3).tolist(),
                "distance_output_to_library": float(
                    np.linalg.norm((out_stats - library_stats) / scale)
                ),
                "distance_query_to_library": float(
                    np.linalg.norm((query_stats - library_stats) / scale)
                ),
            }
    for name, lib in libraries.items():
        result["artists"][name]["end_pressure"] = end_pressure(lib.pose, lib.offsets)
    result["synthesis"] = synthesis
    result["stylisation"] = stylisation
    return result


def pen_report(result: dict) -> str:
    """The measures as tables (docs/pen.md)."""
    names = list(result["artists"])
    lines = [f"correlation analysis (§2.3.1, patches of 2n + 1 = {2 * result['n'] + 1} samples):"]
    lines.append(
        f"  {'artist':8s} {'strokes':>7s} {'similar r':>10s} {'random r':>9s} {'end pressure':>13s}"
    )
    for name, a in result["artists"].items():
        lines.append(
            f"  {name:8s} {a['strokes']:7d} {a['library_similar_r']:10.3f} "
            f"{a['library_random_r']:9.3f} {a['end_pressure']:13.3f}"
        )
    lines.append("artist × artist (row's patches, column's library):")
    lines.append("  " + " " * 8 + "".join(f"{b:>8s}" for b in names))
    for a in names:
        lines.append(f"  {a:8s}" + "".join(f"{result['matrix'][a][b]:8.3f}" for b in names))
    lines.append("pose synthesised on another artist's strokes (§2.7.1), r:")
    lines.append(
        f"  {'library<-query':16s} {'closest':>8s} {'average':>8s} {'optimal':>8s}"
        f" {'vs query truth (optimal)':>25s} {'end pressure c/a/o':>19s}"
    )
    for pair, e in result["synthesis"].items():
        lines.append(
            f"  {pair:16s}"
            + "".join(f" {e[f'synthesised_vs_library_r_{m}']:8.3f}" for m in METHOD_NAMES)
            + f" {e['synthesised_vs_query_truth_r_optimal']:25.3f}  "
            + "/".join(f"{e[f'end_pressure_{m}']:.2f}" for m in METHOD_NAMES)
        )
    lines.append("trajectory stylisation of shaky strokes (§2.6.1):")
    lines.append(
        f"  {'library<-query':16s} {'anchor max px':>13s} {'output→library':>15s}"
        f" {'query→library':>14s}"
    )
    for pair, e in result["stylisation"].items():
        lines.append(
            f"  {pair:16s} {e['anchor_max_px']:13.2f} {e['distance_output_to_library']:15.2f}"
            f" {e['distance_query_to_library']:14.2f}"
        )
    return "\n".join(lines)


METHOD_NAMES = ("closest", "average", "optimal")
