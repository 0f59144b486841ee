"""Progress bars for long work (docs/architecture.md §0, pictures): one per stage, counting
exemplars or captures."""

from __future__ import annotations

import sys
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import TypeVar

from tqdm import tqdm

from pipeline.atomic import sweep_temporaries

T = TypeVar("T")


def progress(items: Iterable[T], desc: str, unit: str) -> Iterator[T]:
    """Iterate with a progress bar on stderr (plain, non-animated lines when not a TTY)."""
    items = list(items)
    return iter(progress_bar(len(items), desc, unit, items))


def progress_bar(total: int, desc: str, unit: str, items: Iterable | None = None) -> tqdm:
    """A progress bar on stderr of ``total`` items (``update()`` as each finishes), the
    one style of every stage."""
    return tqdm(
        items,
        total=total,
        desc=desc,
        unit=unit,
        file=sys.stderr,
        dynamic_ncols=True,
        mininterval=0.5,
        disable=total == 0,
    )


def report(message: str) -> None:
    """Print one line to stderr without breaking an active progress bar."""
    tqdm.write(message, file=sys.stderr)


def sweep_stopped_run(out_dir: Path, stage: str) -> None:
    """Create ``out_dir`` and remove the temporaries a stopped run of ``stage`` left there
    (a SIGKILL mid-write leaves dot-files no stage reads), saying so."""
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    for swept in sweep_temporaries(out_dir):
        report(f"removed {swept}, left by a {stage} that was stopped part-way")
