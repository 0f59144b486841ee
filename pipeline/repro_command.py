"""``python -m pipeline repro [TARGET...] [--jobs N]``: ``dvc repro`` with independent stages
running at the same time (:mod:`pipeline.repro`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pipeline.errors import InputError

HELP = "bring the DVC pipeline up to date, independent stages at the same time"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "targets", nargs="*", metavar="TARGET", help="stages (e.g. release@charcoal); default all"
    )
    parser.add_argument(
        "--jobs", type=int, help="stages at a time (default: PIPELINE_JOBS, else the cores)"
    )


def main(args: argparse.Namespace) -> int:
    from pipeline.parallel import jobs
    from pipeline.repro import StageError, repro

    root = Path.cwd()
    if not (root / "dvc.yaml").is_file():
        raise InputError(root / "dvc.yaml", "no DVC pipeline here", "run it in the project's root")
    n = jobs() if args.jobs is None else args.jobs
    if n < 1:
        raise InputError("--jobs", f"{n} stages at a time", "give a whole number >= 1")
    from dvc.exceptions import DvcException

    say = lambda line: print(line, flush=True)  # noqa: E731
    try:
        outcome = repro(root, args.targets, n, say)
    except KeyError as exc:
        raise InputError(
            root / "dvc.yaml", f"no stage named {exc.args[0]}", "list them with dvc stage list"
        ) from None
    except DvcException as exc:
        problem = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(
            root / "dvc.yaml", f"DVC cannot read the pipeline ({problem})", "fix it as DVC says"
        ) from None
    except StageError as exc:  # dvc.lock could not be written
        raise InputError(
            root / "dvc.lock", str(exc), "free the disk or fix it as DVC says"
        ) from None
    except KeyboardInterrupt:
        print(
            "error: interrupted; the stages that finished are recorded in dvc.lock: "
            "run python -m pipeline repro again to go on",
            file=sys.stderr,
        )
        return 130
    if outcome.failed:
        print(
            f"error: stage{'s' * (len(outcome.failed) > 1)} {', '.join(outcome.failed)} failed "
            f"(output above; {len(outcome.skipped)} stages downstream not run, the others "
            "finished): fix what it names and run python -m pipeline repro again",
            file=sys.stderr,
        )
        return 2
    slowest = sorted(outcome.seconds, key=outcome.seconds.get, reverse=True)[:3]
    said = [f"{len(outcome.seconds)} stages run"]
    if outcome.unchanged:
        said[0] += f", {len(outcome.unchanged)} found up to date"
    if slowest:
        said.append("slowest: " + ", ".join(f"{s} {outcome.seconds[s]:.1f} s" for s in slowest))
    if outcome.seconds or outcome.unchanged:  # else DVC found nothing to do, as said above
        print("; ".join(said))
    return 0
