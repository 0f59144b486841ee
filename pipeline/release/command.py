"""``python -m pipeline release``: a versioned library from the stage outputs
(docs/stages/release.md, docs/formats/library.md)."""

from __future__ import annotations

import argparse
import subprocess
from collections.abc import Callable
from pathlib import Path

from pipeline.errors import InputError

HELP = "assemble a versioned library from the stage outputs"

SECTION_KINDS = {"smears": "smear", "smudges": "smudge", "pigments": "pigment", "pens": "pen"}
"""``params.yaml`` sections whose entries are libraries of one kind; ``libraries`` entries
name their kind (shape or decorative)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--name",
        required=True,
        help="library name (a key of params.yaml: libraries, smears, smudges, pigments or pens)",
    )
    parser.add_argument("--version", required=True, help="semantic version X.Y.Z")
    parser.add_argument("--kind", help="shape | decorative | smear | smudge | pigment | pen")
    parser.add_argument("--chart", type=Path, help="pigment: the chart.json to fit the models on")
    parser.add_argument(
        "--stage-dir",
        type=Path,
        help="smear / smudge / pen: the interactions, smudges or pen stage output "
        "(default processed/<stage>/NAME)",
    )
    parser.add_argument("--out", default="processed/libraries")
    parser.add_argument("--tag", action="store_true", help="also run git tag and dvc push")


def _strokes(args: argparse.Namespace, kind: str, entry: dict) -> Path:
    from pipeline.params import load_params
    from pipeline.release.assemble import assemble_library

    stages = {s: Path("processed", s, args.name) for s in ("mask", "vectorize", "precompute")}
    params = {
        "library": entry,
        **{s: load_params(s) for s in ("decode", "mask", "vectorize", "precompute")},
    }
    return assemble_library(args.name, args.version, kind, stages, params, Path(args.out))


def _interactions(args: argparse.Namespace, kind: str, entry: dict) -> Path:
    from pipeline.params import load_params
    from pipeline.release.interaction import assemble_interaction_library

    stage = Path("processed", "interactions" if kind == "smear" else "smudges", args.name)
    params = {
        "library": entry,
        **{s: load_params(s) for s in ("decode", "mask", "vectorize", "interactions")},
    }
    return assemble_interaction_library(
        args.name, args.version, kind, args.stage_dir or stage, params, Path(args.out)
    )


def _pigments(args: argparse.Namespace, kind: str, entry: dict) -> Path:
    from pipeline.params import load_params
    from pipeline.release.pigment import assemble_pigment_library

    chart = args.chart or _one_chart(args.name)
    # Where the paints file lies is no part of the library (the chart, a hashed source,
    # carries what the paints did to its colours): the record stays machine-independent.
    charts = {k: v for k, v in load_params("charts").items() if k != "paints"}
    params = {"library": entry, "charts": charts}
    return assemble_pigment_library(args.name, args.version, chart, params, Path(args.out))


def _pens(args: argparse.Namespace, kind: str, entry: dict) -> Path:
    from pipeline.params import load_params
    from pipeline.release.pen import assemble_pen_library

    stage = args.stage_dir or Path("processed", "pen", args.name)
    # Where the recordings lie is no part of the library (their hashes are its sources).
    params = {
        "library": {k: v for k, v in entry.items() if k != "recordings"},
        "pen": load_params("pen"),
    }
    return assemble_pen_library(args.name, args.version, stage, params, Path(args.out))


ASSEMBLERS: dict[str, Callable[[argparse.Namespace, str, dict], Path]] = {
    "shape": _strokes,
    "decorative": _strokes,
    "smear": _interactions,
    "smudge": _interactions,
    "pigment": _pigments,
    "pen": _pens,
}
"""Library kind → how its release is assembled (returns the release folder)."""


def _one_chart(name: str) -> Path:
    """The one ``processed/charts/<name>/*/chart.json`` a pigment library is built from."""
    found = sorted(Path("processed/charts", name).glob("*/chart.json"))
    if len(found) != 1:
        raise InputError(
            f"processed/charts/{name}",
            f"{len(found)} charts match (a pigment library is fitted on one)",
            "pass --chart PATH/chart.json, or run dvc repro first",
        )
    return found[0]


def library_entry(name: str, kind: str | None) -> tuple[str, dict]:
    """The kind and ``params.yaml`` entry of library ``name`` (``kind`` overrides)."""
    from pipeline.params import load_params

    entry = load_params("libraries").get(name, {})
    for section, section_kind in SECTION_KINDS.items():
        if name in load_params(section):
            entry, kind = load_params(section)[name], kind or section_kind
    kind = kind or entry.get("kind", "shape")
    if kind not in ASSEMBLERS:
        raise InputError(
            "--kind", f"no library kind {kind!r}", f"use one of {', '.join(ASSEMBLERS)}"
        )
    return kind, entry


def main(args: argparse.Namespace) -> int:
    from pipeline.release.assemble import release_commands

    kind, entry = library_entry(args.name, args.kind)
    target = ASSEMBLERS[kind](args, kind, entry)
    print(f"released {target}")
    for command in release_commands(args.name, args.version):
        if args.tag:
            subprocess.run(command, check=True)
        else:
            print("to publish: " + " ".join(command))
    return 0
