"""Pen benchmark (HelpingHand, §2.5–§2.6): pose and stylisation of a 100-sample stroke from
a 150-stroke library, beside the brute-force k-NN search the index replaces."""

from __future__ import annotations

import numpy as np

from pipeline.bench.timing import median_seconds

LIBRARY_STROKES = 150
QUERY_SAMPLES = 100


def bench_hand():
    """A Hand over the first 150 strokes of a simulated artist's pages, and a 100-sample
    query stroke of another artist (at the library's spacing)."""
    from pipeline.formats.pen import parse_recording
    from pipeline.library.reader import PenStrokes
    from pipeline.params import load_params
    from pipeline.pen.strokes import library_strokes
    from pipeline.runtime.hand import Hand
    from pipeline.simulate.pen import draw_page, pen_artist

    spacing = float(load_params("pen")["spacing_px"])

    def strokes(name: str, seed: int, number: int) -> PenStrokes:
        artist = pen_artist(name, seed, number)
        pages = [
            parse_recording(draw_page(artist, p, seed + 1), name) for p in ("pangram", "drawing")
        ]
        return library_strokes(pages, spacing).pen_strokes()

    full = strokes("ada", 31, 0)
    end = int(full.offsets[LIBRARY_STROKES])
    library = PenStrokes(
        full.positions[:end],
        full.pose[:end],
        full.offsets[: LIBRARY_STROKES + 1],
        {k: v[:end] for k, v in full.features.items()},
        full.spacing,
    )
    other = strokes("ben", 131, 1)
    lengths = np.diff(other.offsets)
    k = int(np.flatnonzero(lengths >= QUERY_SAMPLES)[0])
    a = int(other.offsets[k])
    return Hand(library), other.positions[a : a + QUERY_SAMPLES]


def run(repeats: int = 50) -> int:
    hand, query = bench_hand()
    index = hand.pose_index
    F = hand.features(query)
    k = hand.weights.k
    library = index.features

    squared = (library * library).sum(axis=1)

    def brute_force():
        """Every distance (one matrix product), then the k smallest per row."""
        d2 = squared[None, :] + (F * F).sum(axis=1)[:, None] - 2.0 * F @ library.T
        return np.argpartition(d2, k - 1, axis=1)[:, :k]

    exact = brute_force()
    _, approximate = index.nearest(F, k)
    recall = np.mean([len(set(e) & set(a)) / k for e, a in zip(exact, approximate, strict=True)])
    t_brute = median_seconds(brute_force, repeats)
    t_index = median_seconds(lambda: index.nearest(F, k), repeats)
    print(
        f"pen bench: {len(hand.strokes.offsets) - 1}-stroke library "
        f"({len(library)} samples), a {len(query)}-sample query, median of {repeats}"
    )
    print(
        f"  {k}-NN of every query sample: brute force {1000 * t_brute:.2f} ms, "
        f"index {1000 * t_index:.2f} ms ({t_brute / t_index:.1f}x; recall {recall:.2f})"
    )
    for method in ("closest", "average", "optimal"):
        t = median_seconds(lambda m=method: hand.pose(query, m), repeats)
        goal = " (goal <= 10)" if method == "optimal" else ""
        print(f"  pose, {method:8s}: {1000 * t:.2f} ms{goal}")
    t_style = median_seconds(lambda: hand.stylize(query), repeats)
    print(f"  stylisation: {1000 * t_style:.2f} ms (goal <= 30)")
    return 0
