"""DecoBrush benchmark: a 1000-px decorative stroke, against the warp-only path."""

from __future__ import annotations

from pipeline.bench.timing import median_seconds
from pipeline.runtime.command import DEMO_DECORATIVE


def run(repeats: int = 5) -> int:
    """Seconds per 1000 px of DecoBrush (§4.5: matching, ARAP, graph cut, three levels of
    coordinate synthesis) for each sample decorative library, beside the warp-only stroke
    of the same library (§3.6.2) in the same run; and the brush's set-up."""
    import numpy as np

    from pipeline.library import LibraryError, latest_release, load
    from pipeline.runtime.preview import long_queries

    measured = 0
    path = dict(long_queries())["sine"] + 100.0
    length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    print(f"deco (median of {repeats}), a 1000-px sine wave at each library's median thickness:")
    for name in DEMO_DECORATIVE:
        try:
            library = load(latest_release(name))
        except LibraryError as exc:
            print(f"  {exc}: not measured")
            continue
        t_deco, t_warp, t_setup = _timings(library, path, repeats)
        per = 1000.0 / length
        print(
            f"  {name}: {t_deco * per:.2f} s per 1000 px (goal ≤ 1.0 s); warp only "
            f"{t_warp * per:.2f} s ({t_deco / t_warp:.1f}x of it); brush set-up {t_setup:.2f} s"
        )
        measured += 1
    return 0 if measured else 2


def _timings(library, path, repeats: int) -> tuple[float, float, float]:
    """Median seconds of a DecoBrush stroke, a warp-only stroke and a DecoBrush set-up."""
    from pipeline.runtime.brush import Brush
    from pipeline.runtime.deco import DecoBrush

    deco, warp = DecoBrush(library), Brush(library)
    width = deco.median_thickness
    deco.stroke(path, width=width)  # the neighbourhood trees are built on first use
    return (
        median_seconds(lambda: deco.stroke(path, width=width), repeats),
        median_seconds(lambda: warp.stroke(path, width=width), repeats),
        median_seconds(lambda: DecoBrush(library), max(3, repeats // 2)),
    )
