"""Run a stage's per-capture or per-exemplar work on every core, results in input order.

A stage's items are independent (each writes its own output folder), so they are spread
over worker processes; the stage then collects the results in the order of its inputs, so
what it writes from them (contact sheets, summaries) is the same for any number of workers.

The number of workers is ``PIPELINE_JOBS`` (an environment variable, because it changes
how fast a stage runs, never what it writes), by default the cores this process may use.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from typing import Literal, TypeVar

import numpy as np
from tqdm import tqdm

from pipeline.progress import progress

T = TypeVar("T")
R = TypeVar("R")


@dataclass(frozen=True)
class ItemResult:
    """What one item of a stage's work hands back to the stage (it has written its outputs).

    ``messages`` are the lines to report (``error: …``, ``warning: …``, ``note: …``),
    ``tile`` its contact-sheet thumbnail and caption, None when nothing was written.
    """

    outcome: Literal["done", "unchanged", "skipped", "failed"]
    messages: list[str] = field(default_factory=list)
    tile: tuple[np.ndarray, list[str]] | None = None


def jobs() -> int:
    """Worker processes a stage uses: ``PIPELINE_JOBS``, else this process's usable cores."""
    value = os.environ.get("PIPELINE_JOBS", "").strip()
    if value:
        try:
            n = int(value)
        except ValueError:
            raise ValueError(f"PIPELINE_JOBS={value!r}: set it to a whole number >= 1") from None
        if n < 1:
            raise ValueError(f"PIPELINE_JOBS={value!r}: set it to a whole number >= 1")
        return n
    return len(os.sched_getaffinity(0))


def ordered_map(func: Callable[[T], R], items: Iterable[T], desc: str, unit: str) -> Iterator[R]:
    """``map(func, items)`` over :func:`jobs` processes, with a progress bar.

    Results come back in the order of ``items``. This process is one of the jobs: it
    takes, front first, every item no worker has started, so it works while the workers
    start up, and with one job (or one item) everything runs here. Workers are forked from
    a server that has imported ``func``'s module once, so none inherits this process's
    threads (OpenImageIO's pool) and none pays the imports again. ``func`` and the items
    must be picklable (a module-level function, or a :func:`functools.partial` of one); an
    exception in a worker is raised here when its item's turn comes, and the items not yet
    started are dropped.
    """
    items = list(items)
    n = min(jobs(), len(items))
    if n <= 1:
        yield from map(func, progress(items, desc=desc, unit=unit))
        return
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload([getattr(func, "func", func).__module__])
    pool = ProcessPoolExecutor(max_workers=n - 1, mp_context=context)
    bar = tqdm(
        total=len(items),
        desc=f"{desc} ({n} jobs)",
        unit=unit,
        file=sys.stderr,
        dynamic_ncols=True,
        mininterval=0.5,
    )
    try:
        futures = [pool.submit(func, item) for item in items]
        here: dict[int, R] = {}  # results of the items this process took
        failure: tuple[int, Exception] | None = None  # the first of them that raised
        front = 0  # the next item this process may take
        for i in range(len(items)):
            while i not in here and not futures[i].done():
                # A pending future cancels; a started one is left to its worker.
                while failure is None and front < len(items) and not futures[front].cancel():
                    front += 1
                if failure is not None or front == len(items):
                    wait([futures[i]])
                    break
                try:
                    here[front] = func(items[front])
                except Exception as exc:  # raised when its turn comes, like a worker's
                    failure = (front, exc)
                bar.update()
                front += 1
            if failure is not None and failure[0] == i:
                raise failure[1]
            if i in here:
                yield here.pop(i)
            else:
                result = futures[i].result()
                bar.update()
                yield result
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
        bar.close()
