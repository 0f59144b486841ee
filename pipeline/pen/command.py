"""``python -m pipeline pen``: simulate, import and prepare pen recordings (§2.3)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = (
    "pen recordings: simulate the sample artists, import .cyn/.svc, build a pen library's strokes"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("action", choices=["simulate", "import", "strokes"])
    parser.add_argument(
        "inputs", nargs="*", type=Path, help="import: .cyn/.svc files; strokes: a recordings folder"
    )
    parser.add_argument("--artist", help="import: the artist's name (raw/pen/ARTIST/)")
    parser.add_argument("--name", help="strokes: the pen library (a key of params.yaml: pens)")
    parser.add_argument("--out", type=Path, help="output folder")
    parser.add_argument(
        "--surface",
        type=float,
        nargs=2,
        default=(2000.0, 2000.0),
        metavar=("W", "H"),
        help="import .cyn: px of its 0-1 range (default 2000 2000)",
    )
    parser.add_argument(
        "--px-per-unit", type=float, default=0.1, help="import .svc: px per tablet unit"
    )


def _simulate(args: argparse.Namespace) -> int:
    from pipeline.atomic import atomic_dir, dumps_json, write_bytes_atomic
    from pipeline.errors import InputError
    from pipeline.params import load_params
    from pipeline.simulate.pen import PAGES, sample_recordings

    params = load_params("sample_pen")
    unknown = [p for p in params["pages"] if p not in PAGES]
    if unknown:
        raise InputError(
            "params.yaml", f"sample_pen.pages names {unknown}", f"use {' or '.join(PAGES)}"
        )
    out = args.out or Path("raw/sample_pen")
    truth = {}
    with atomic_dir(out) as tmp:
        for name, (artist, pages) in sample_recordings(params).items():
            truth[name] = artist.to_json()
            for page, recording in pages.items():
                write_bytes_atomic(tmp / name / f"{page}.json", dumps_json(recording).encode())
        write_bytes_atomic(tmp / "truth.json", dumps_json(truth).encode())
    print(f"sample pen recordings of {', '.join(params['artists'])} in {out}")
    return 0


def _import(args: argparse.Namespace) -> int:
    from pipeline.atomic import dumps_json, write_bytes_atomic
    from pipeline.errors import InputError
    from pipeline.formats.annotation import ID_PATTERN
    from pipeline.pen.importers import import_recording

    if not args.artist or not ID_PATTERN.match(args.artist):
        raise InputError(
            "--artist", "an artist name is needed", "give --artist NAME (letters, digits)"
        )
    if not args.inputs:
        raise InputError("pen import", "no files given", "name .cyn or .svc files")
    out = (args.out or Path("raw/pen")) / args.artist
    failed = 0
    for file in args.inputs:
        try:
            obj = import_recording(file, args.artist, tuple(args.surface), args.px_per_unit)
        except InputError as exc:
            print(f"error: {exc}", file=sys.stderr)
            failed += 1
            continue
        target = out / f"{obj['page']}.json"
        write_bytes_atomic(target, dumps_json(obj).encode())
        print(f"{file} → {target}: {len(obj['strokes'])} strokes")
    return 2 if failed else 0


def _strokes(args: argparse.Namespace) -> int:
    from pipeline.errors import InputError
    from pipeline.params import load_params
    from pipeline.pen.stage import run_pen_stage

    if len(args.inputs) != 1 or not args.out:
        raise InputError("pen strokes", "needs one recordings folder and --out", "see --help")
    params = dict(load_params("pen"))
    if args.name:
        params.update(
            {
                k: v
                for k, v in load_params("pens").get(args.name, {}).items()
                if k in ("spacing_px", "min_samples", "positional")
            }
        )
    summary = run_pen_stage(args.inputs[0], args.out, params)
    print(f"{args.out}: {summary['strokes']} strokes, {summary['samples']} samples")
    return 0


def main(args: argparse.Namespace) -> int:
    return {"simulate": _simulate, "import": _import, "strokes": _strokes}[args.action](args)
