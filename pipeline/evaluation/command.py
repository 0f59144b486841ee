"""``python -m pipeline eval``: a stage against simulator truth, or the runtime against the
exemplars (docs/stages/decode.md, docs/stages/charts.md, docs/runtime.md, docs/pen.md)."""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

from pipeline.errors import InputError

HELP = "evaluate a stage against simulator truth, or the runtime against exemplars"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    p = parser
    p.add_argument("stage", choices=list(EVALUATIONS))
    p.add_argument("--truth", type=Path, help="decode: simulator truth folder")
    p.add_argument("--decoded", type=Path, help="decode: decoded folder")
    p.add_argument(
        "--paints",
        help="charts: measured K/S of the paints the synthetic charts are made of "
        "(default: the Golden acrylic table shipped in pipeline/pigment/data/)",
    )
    p.add_argument("--n", type=int, default=8, help="charts: base pigments per chart")
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3], help="charts: chart seeds")
    p.add_argument(
        "--k",
        metavar="K",
        help="charts: primaries of the KM model, auto or 1-6 (default params.yaml: charts.k)",
    )
    p.add_argument(
        "--bands",
        type=int,
        metavar="L",
        help="charts: wavelength bands of the KM model, 3 to the paints' wavelengths "
        "(default 8, as §5.5.3)",
    )
    p.add_argument(
        "--library",
        type=Path,
        nargs="+",
        help="runtime: released stroke, smear and smudge libraries; deco: decorative ones "
        "(default: the latest release of every one under processed/libraries); spines: "
        "params.yaml library names (default: every one)",
    )
    p.add_argument(
        "--queries", type=int, default=60, help="pen: strokes of each other artist per library"
    )
    p.add_argument(
        "--offsets",
        type=float,
        nargs="+",
        help="deco: shifts (px) of the long queries, each shift another stroke "
        "(default 0 0.25 0.5 0.75 1.1 1.6)",
    )
    p.add_argument("--json", action="store_true")


def _decode(args: argparse.Namespace) -> int:
    from pipeline.evaluation.decode_eval import evaluate_decode

    if args.truth is None or args.decoded is None:
        print("error: eval decode needs --truth DIR and --decoded DIR", file=sys.stderr)
        return 2
    try:
        result = evaluate_decode(args.truth, args.decoded)
    except FileNotFoundError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(result, indent=2, sort_keys=True))
    else:
        for key, value in result.items():
            if key != "captures":
                print(f"{key:32s} {value}")
    return 0


def _charts(args: argparse.Namespace) -> int:
    from pipeline.evaluation.chart_eval import evaluate_charts, table_5_1
    from pipeline.params import load_params
    from pipeline.pigment.fitting import N_BANDS, km_primaries
    from pipeline.pigment.paints import read_paints

    measured = len(read_paints(args.paints).wavelengths_nm)  # a clear error when missing
    if args.k is None:
        k = km_primaries(load_params("charts").get("k", "auto"))
    else:
        k = km_primaries(args.k, "--k")
    bands = N_BANDS if args.bands is None else args.bands
    if not 3 <= bands <= measured:
        fix = f"give 3-{measured} (the paints are measured at {measured} wavelengths)"
        raise InputError("--bands", f"{bands} bands", fix)
    result = evaluate_charts(args.paints, n=args.n, seeds=tuple(args.seeds), k=k, n_bands=bands)
    if args.json:
        print(json.dumps(result, indent=2, sort_keys=True))
    else:
        said = "chosen per fold by validation on its training chart" if k is None else k
        print(
            f"hold-one-out ΔE76, N = {args.n}, K = {said}, {bands} bands, "
            f"chart seeds {args.seeds} (mean):"
        )
        print(table_5_1(result))
        for run in result["per_seed"]:
            print(f"  {run['chart']} seed {run['seed']}: KM primaries per fold {run['km_k']}")
        floor = result["band_floor"]
        print(
            f"the paints' own K and S averaged over {bands} bands: "
            f"thin {floor['thin']:.2f}, thick {floor['thick']:.2f} ΔE76 from the charts"
        )
    return 0


INTERACTION_KINDS = ("smear", "smudge")


def _latest_releases() -> Iterator:
    """The latest release of every library under ``processed/libraries``, loaded one by one
    as they are asked for."""
    from pipeline.library import latest_release, load

    names = sorted(p.name for p in Path("processed/libraries").glob("*") if p.is_dir())
    return (load(latest_release(name)) for name in names)


def _runtime_libraries(paths: list[Path] | None, kinds: tuple[str, ...]) -> list:
    """The libraries ``eval runtime`` (or ``deco``) measures: those named, each of one of
    ``kinds``, else the latest release of every one of those kinds."""
    from pipeline.library import load

    if paths:
        libraries = [load(path) for path in paths]
    else:
        libraries = [lib for lib in _latest_releases() if lib.kind in kinds]
        if not libraries:
            said = " or ".join(kinds)
            raise InputError("processed/libraries", f"no {said} library released", "run ./run demo")
    for library in libraries:
        if library.kind not in kinds:
            raise InputError(
                library.path,
                f"a {library.kind!r} library is not measured here",
                f"give --library a library of kind {' or '.join(kinds)}",
            )
    return libraries


def _shape_brush(strokes: list):
    """The stroke library that paints the bar of the smear and smudge scenes: the first
    shape library measured, else the latest shape release."""
    for library in itertools.chain(strokes, _latest_releases()):
        if library.kind == "shape":
            return library
    raise InputError(
        "processed/libraries",
        "smears and smudges are measured over a shape library's paint; none is released",
        "give --library a shape library too",
    )


def _runtime(args: argparse.Namespace) -> int:
    from pipeline.evaluation.interaction_eval import evaluate_interaction, interaction_line
    from pipeline.evaluation.runtime_eval import evaluate_library, report_line
    from pipeline.runtime.brush import STROKE_KINDS

    libraries = _runtime_libraries(args.library, (*STROKE_KINDS, *INTERACTION_KINDS))
    strokes = [lib for lib in libraries if lib.kind in STROKE_KINDS]
    interactions = [lib for lib in libraries if lib.kind in INTERACTION_KINDS]
    brush = _shape_brush(strokes) if interactions else None
    results: dict[str, list] = {"strokes": [], "smear": [], "smudge": []}
    for library in strokes:
        results["strokes"].append(evaluate_library(library, progress=not args.json))
        if not args.json:
            print(report_line(results["strokes"][-1]), flush=True)
    for library in interactions:
        results[library.kind].append(evaluate_interaction(library, brush))
        if not args.json:
            print(interaction_line(results[library.kind][-1]), flush=True)
    if args.json:
        print(json.dumps(results, indent=2, sort_keys=True))
    return 0


def _deco(args: argparse.Namespace) -> int:
    from pipeline.evaluation.deco_eval import SHIFTS, deco_report, evaluate_deco

    libraries = _runtime_libraries(args.library, ("decorative",))
    results = []
    for library in libraries:
        results.append(evaluate_deco(library, offsets=tuple(args.offsets or SHIFTS)))
        if not args.json:
            print(deco_report(results[-1]), flush=True)
    if args.json:
        print(json.dumps(results, indent=2, sort_keys=True))
    return 0


def _spines(args: argparse.Namespace) -> int:
    from pipeline.evaluation.vectorize_eval import evaluate_spines, summarise_spines
    from pipeline.params import load_params

    entries = load_params("libraries")
    names = [Path(p).name for p in args.library] if args.library else sorted(entries)
    results = {}
    for name in names:
        if name not in entries:
            fix = "use a name under libraries: in params.yaml"
            raise InputError("params.yaml", f"no library {name!r}", fix)
        built = Path("processed/mask") / name, Path("processed/vectorize") / name
        for folder in built:
            if not folder.is_dir():
                raise InputError(folder, "not built", f"run ./run pipeline repro vectorize@{name}")
        rows = evaluate_spines(*built, Path("raw") / entries[name]["session"])
        results[name] = {**summarise_spines(rows), "per_exemplar": rows} if rows else None
        if not args.json:
            print(_spines_line(name, results[name]), flush=True)
    if args.json:
        print(json.dumps(results, indent=2, sort_keys=True))
    return 0


def _spines_line(name: str, result: dict | None) -> str:
    if result is None:
        return f"{name:16s} no simulator truth"
    e, d = result["end_error_px"], result["mean_distance_px"]
    return (
        f"{name:16s} {result['exemplars']:3d} exemplars  end error px median {e['median']:6.2f}"
        f" p90 {e['p90']:6.2f} max {e['max']:6.2f}   mean distance px median {d['median']:5.2f}"
        f" max {d['max']:5.2f}"
    )


def _pen(args: argparse.Namespace) -> int:
    from pipeline.evaluation.pen_eval import evaluate_pen, pen_report
    from pipeline.params import load_params

    result = evaluate_pen(load_params("sample_pen"), load_params("pen"), args.queries)
    print(json.dumps(result, indent=2, sort_keys=True) if args.json else pen_report(result))
    return 0


EVALUATIONS: dict[str, Callable[[argparse.Namespace], int]] = {
    "decode": _decode,
    "charts": _charts,
    "runtime": _runtime,
    "pen": _pen,
    "deco": _deco,
    "spines": _spines,
}
"""What ``eval`` measures → how."""


def main(args: argparse.Namespace) -> int:
    return EVALUATIONS[args.stage](args)
