"""``python -m pipeline study report``: the real-or-synthetic study's answers (§3.8)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

HELP = "the real-or-synthetic study: share of correct picks per library and condition"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("action", choices=["report"])
    parser.add_argument("--study", type=Path, default=Path("processed/study"))
    parser.add_argument("--json", action="store_true")


def main(args: argparse.Namespace) -> int:
    from pipeline.errors import InputError
    from pipeline.studio.study import StudyError, study_report

    try:
        rows = study_report(args.study)
    except StudyError as exc:
        raise InputError(args.study, str(exc), "move the file away or restore it") from None
    if args.json:
        print(json.dumps(rows, indent=2, sort_keys=True))
        return 0
    if not rows:
        print(f"{args.study}: no answers yet (the studio's /study/ page records them)")
        return 0
    print("real or synthetic? share of correct picks (50 % = cannot tell; §3.8, Table 3.1)")
    print(
        f"  {'library':16s} {'condition':9s} {'answers':>7s} {'correct':>8s} {'95 % interval':>15s}"
    )
    for r in rows:
        lo, hi = r["ci95"]
        print(
            f"  {r['library']:16s} {r['condition']:9s} {r['answers']:7d} {r['share']:8.1%}"
            f"   {lo:5.1%}–{hi:5.1%}"
        )
    return 0
