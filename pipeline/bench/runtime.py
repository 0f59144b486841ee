"""Runtime benchmark: one 1000-px stroke synthesised and composited."""

from __future__ import annotations

import copy

from pipeline.bench.timing import median_seconds


def run(repeats: int = 5) -> int:
    """One 1000-px stroke synthesised and composited on a 1000×1000 canvas; load + first stroke.

    Baseline in the same run: the longest exemplar stretched along the whole path (no
    matching; the same query, warp and compositing). The canvas is made once, outside the
    timing (an app paints on the canvas it has); load + first stroke includes making it.
    """
    import numpy as np

    from pipeline.library import LibraryError, latest_release, load
    from pipeline.runtime import Brush, Canvas, Interaction

    try:
        release = latest_release("dry_brush")
    except LibraryError as exc:
        print(f"{exc}")
        return 2
    t = np.linspace(0.0, 1.0, 400)
    points = np.stack([50 + 900 * t, 500 + 200 * np.sin(2.2 * np.pi * t) * t], axis=1)
    length = float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())
    pressure = 0.4 + 0.6 * np.sin(np.pi * t)
    brush = Brush(load(release))

    canvas = Canvas(1000, 1000)  # painted on again and again: the canvas exists already

    def ours():
        canvas.paint(brush.stroke(points, pressure, width=60, color="#803020"))

    def naive():
        canvas.paint(brush.stroke(points, pressure, width=60, color="#803020", naive=True))

    def first_stroke():
        b = Brush(load(release))
        Canvas(1000, 1000).paint(b.stroke(points, pressure, width=60, color="#803020"))

    t_ours = median_seconds(ours, repeats)
    t_naive = median_seconds(naive, repeats)
    t_first = median_seconds(first_stroke, max(3, repeats // 2))
    print(f"runtime (median of {repeats}), a {length:.0f}-px stroke on a 1000×1000 canvas:")
    print(
        f"  synthesise + composite: {t_ours * 1e3:.0f} ms (goal ≤ 100 ms); one exemplar "
        f"stretched along the path: {t_naive * 1e3:.0f} ms ({t_ours / t_naive:.1f}x of it)"
    )
    print(
        f"  library load + index + first stroke: {t_first * 1e3:.0f} ms "
        f"({t_first / t_ours:.1f}x of a stroke with the library loaded)"
    )
    try:
        smear_release = latest_release("smear")
    except LibraryError as exc:
        print(f"  {exc}: smear not measured")
        return 0
    smear = Interaction(load(smear_release))
    painted = Canvas(1000, 1000)
    for x in (250, 500, 750):  # three bars the stroke crosses
        painted.paint(brush.stroke([[x, 80], [x, 920]], width=70, color="#2040c0"))
    stroke = brush.stroke(points, pressure, width=60, color="#803020")

    def over(smear_with) -> float:
        """Median seconds of the paint call alone, each on a fresh copy of the bars."""
        return median_seconds(
            lambda canvas: canvas.paint(stroke, smear=smear_with),
            repeats,
            setup=lambda: copy.deepcopy(painted),
        )

    t_plain, t_smear = over(None), over(smear)
    print(
        f"  compositing that stroke over three painted bars: plain {t_plain * 1e3:.0f} ms, "
        f"smeared {t_smear * 1e3:.0f} ms (+{(t_smear - t_plain) * 1e3:.0f} ms for the "
        f"crossings and warped operators)"
    )
    return 0
