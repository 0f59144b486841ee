"""Run a stage's per-capture or per-exemplar work on every core, results in input order.

A stage's items are independent (each writes its own output folder), so they are spread
over worker processes; the stage then collects the results in the order of its inputs, so
what it writes from them (contact sheets, summaries) is the same for any number of workers.

The number of workers is ``PIPELINE_JOBS`` (an environment variable, because it changes
how fast a stage runs, never what it writes), by default the cores this process may use.
Under ``pipeline repro`` that is the most it may use: each worker beyond the stage's first
runs an item only on a core it takes from the pool the stages share (:mod:`pipeline.cores`).
With ``PIPELINE_SCHEDULER`` set the same items run on a Dask cluster instead
(:mod:`pipeline.cluster`, docs/cluster.md), with the same results in the same order.
A stage's items run through :func:`run_items`, in worker processes that take one item at a
time: a native crash (a decoder's segfault) ends its worker and costs that item only (a
new worker takes the next), and anything else an item raises is one ``error:`` line
naming it. A worker runs item after item, so what an item loads (imports, numba's
compiled code) is loaded once per worker, not once per item. :func:`ordered_map` is for
work that is one computation split in parts (KM restarts, chart folds): an exception
there is raised in order.

As with any multiprocessing in Python, workers import the main module: a script that
calls a function using :func:`ordered_map` needs an ``if __name__ == "__main__":`` guard
(``python -m pipeline`` and pytest have one).
"""

from __future__ import annotations

import errno
import functools
import multiprocessing
import os
import select
import signal
import threading
from collections import Counter
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from multiprocessing import forkserver
from multiprocessing.connection import Connection
from multiprocessing.connection import wait as connection_wait
from pathlib import Path
from typing import Literal, TypeVar

import numpy as np

from pipeline import cluster, cores
from pipeline.atomic import sweep_temporaries
from pipeline.errors import InputError
from pipeline.progress import progress, progress_bar, report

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
    parts: tuple[tuple[np.ndarray, list[str]], ...] = ()
    """Tiles of what one item made several of (the exemplars cut from one capture)."""


WORKER_ENVIRONMENT = {"PIPELINE_JOBS": "1"}
"""What worker processes run with: no pools of their own (an item that itself calls
:func:`ordered_map`, a KM fit inside a chart evaluation, runs its part in its worker).
Everything else they inherit, the BLAS thread count too: the last bits of a solve depend
on it, and an item must come out the same whichever process ran it."""


def _become_worker(stage_pid: int) -> None:
    """What a worker process does first: take :data:`WORKER_ENVIRONMENT` and end with the
    stage (:func:`exit_with`)."""
    os.environ.update(WORKER_ENVIRONMENT)
    exit_with(stage_pid)


def _single_threaded() -> bool:
    """True when this process runs one OS thread (Linux: one entry in /proc/self/task), so
    a fork copies no lock another thread holds (OpenImageIO's pool, BLAS)."""
    try:
        return len(os.listdir("/proc/self/task")) == 1
    except OSError:
        return False


def _context(func: Callable) -> multiprocessing.context.BaseContext:
    """Where workers come from: a fork of this process while it runs one thread (its
    imports and numba's compiled code are there already, nothing to load again), else a
    fork server that imports ``func``'s module once (a fork of a threaded process could
    inherit a lock held by a thread it does not have)."""
    if _single_threaded():
        return multiprocessing.get_context("fork")
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload([_module(func)])
    forkserver.ensure_running()
    return context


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


def exit_with(stage_pid: int) -> None:
    """End this worker as soon as the stage's process ``stage_pid`` ends, however it ends.

    A worker forked from the fork server would not notice a stage killed by SIGKILL (the
    server stays alive while any worker does), nor would a worker forked from the stage
    that is busy with an item: a daemon thread waits on a pidfd of the stage (Linux ≥ 5.3;
    elsewhere nothing is watched) and exits the worker.
    """
    try:
        watched = os.pidfd_open(stage_pid)
    except ProcessLookupError:
        os._exit(1)  # the stage has ended already
    except (AttributeError, OSError):
        return

    def watch() -> None:
        select.select([watched], [], [])
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-stage", daemon=True).start()


def ordered_map(func: Callable[[T], R], items: Iterable[T], desc: str, unit: str) -> Iterator[R]:
    """``map(func, items)`` over :func:`jobs` processes, with a progress bar.

    Results come back in the order of ``items``. Items are handed out front first, each to
    whichever process is free: this process is one of the jobs (so it works while the
    workers start up), and each worker holds one item at a time (so none sits on a queued
    item while another process idles). With one job, or one item, everything runs here.
    Workers are forked from this process while it runs one thread, else from a server that
    has imported ``func``'s module once (:func:`_context`), so none pays the imports again
    and none inherits another thread's lock (OpenImageIO's pool). ``func`` and the items
    must be picklable (a module-level function, or a :func:`functools.partial` of one).
    An exception is raised here when its item's turn comes; no item after it is started.
    """
    items = list(items)
    address = cluster.scheduler()
    if address is not None and items:
        for outcome in cluster.cluster_map(address, func, items, desc, unit, _module(func)):
            if isinstance(outcome, BaseException):
                raise outcome
            yield outcome
        return
    n = min(jobs(), len(items))
    if n <= 1:
        yield from map(func, progress(items, desc=desc, unit=unit))
        return
    pool = ProcessPoolExecutor(
        max_workers=n - 1,
        mp_context=_context(func),
        initializer=_become_worker,
        initargs=(os.getpid(),),
    )
    bar = progress_bar(len(items), f"{desc} ({_jobs_said(n)})", unit)
    done: dict[int, Future] = {}  # finished items, by index, not yet yielded
    running: dict[int, Future] = {}  # items in a worker
    slots: dict[int, cores.Slot] = {}  # the core each item in a worker holds
    front = 0  # the next item to hand out
    failed = False  # an item raised: hand out no more
    try:
        for turn in range(len(items)):
            while turn not in done:
                for i in [i for i, future in running.items() if future.done()]:
                    done[i] = running.pop(i)
                    slots.pop(i).give_back()
                    failed |= done[i].exception() is not None
                    bar.update()
                while not failed and front < len(items) and len(running) < n - 1:
                    slot = cores.take_extra()
                    if slot is None:  # the other stages' cores are busy: run it here
                        break
                    slots[front] = slot
                    running[front] = pool.submit(func, items[front])
                    front += 1
                if turn in done:
                    break
                if not failed and front < len(items):
                    done[front] = _run_here(func, items[front])
                    failed |= done[front].exception() is not None
                    bar.update()
                    front += 1
                else:
                    wait(running.values(), return_when=FIRST_COMPLETED)
            yield done.pop(turn).result()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
        for slot in slots.values():
            slot.give_back()
        bar.close()


def _run_here(func: Callable[[T], R], item: T) -> Future:
    """``func(item)`` in this process, as a finished future (its result or its exception)."""
    future: Future = Future()
    try:
        future.set_result(func(item))
    except Exception as exc:  # raised when its turn comes, like a worker's
        future.set_exception(exc)
    return future


def _name(item: object) -> str:
    """How an error line names an item: its path, or a short repr."""
    text = str(item)
    return text if len(text) <= 160 else text[:157] + "..."


def _guarded(func: Callable[[T], ItemResult], item: T) -> ItemResult:
    """``func(item)``, with everything a bad input or the machine can raise turned into one
    ``error:`` line naming the item and what to do (docs/errors.md)."""
    try:
        return func(item)
    except InputError as exc:
        return ItemResult("failed", [f"error: {exc}"])
    except MemoryError:
        fix = "free memory, or run fewer items at once (PIPELINE_JOBS=1)"
        return ItemResult("failed", [f"error: {_name(item)}: out of memory; {fix}"])
    except OSError as exc:
        where = f" ({exc.filename})" if exc.filename else ""
        fix = OS_FIXES.get(exc.errno, "check the file and its folder")
        said = exc.strerror or str(exc) or type(exc).__name__
        return ItemResult("failed", [f"error: {_name(item)}: {said}{where}; {fix}"])
    except Exception as exc:  # a bug, or an input nothing checks: that item only
        return _unexpected(item, exc)


def _unexpected(item: object, exc: BaseException) -> ItemResult:
    """The ``error:`` line of an item that raised what nothing expects (a bug)."""
    said = f"{type(exc).__name__}: {exc}"[:300]
    fix = "please report it with this file (the other items went on)"
    return ItemResult("failed", [f"error: {_name(item)}: unexpected {said}; {fix}"])


OS_FIXES = {
    errno.ENOSPC: "free disk space and run the stage again",
    errno.EDQUOT: "free disk space (quota) and run the stage again",
    errno.EACCES: "make the output folder writable, or choose another --out",
    errno.EPERM: "make the output folder writable, or choose another --out",
    errno.EROFS: "the output folder is read-only: choose another --out",
    errno.ENOENT: "check that the file exists",
}
"""What to do about the operating-system errors an item meets most."""


def _serve(func: Callable[[T], ItemResult], requests, answers, stage_pid: int) -> None:
    """A worker: run the items sent on ``requests`` one after another, each result sent
    back on ``answers``, until None (or the stage's end of the pipe) comes."""
    _become_worker(stage_pid)
    try:
        while True:
            try:
                item = requests.recv()
            except EOFError:
                return
            if item is None:
                return
            answers.send(_guarded(func, item))
    finally:
        answers.close()


def _crashed(item: object, exitcode: int | None) -> ItemResult:
    if exitcode is not None and exitcode < 0:
        how = f"signal {-exitcode}, {signal.Signals(-exitcode).name}"
    else:
        how = f"exit status {exitcode}"
    fix = "the file may be corrupt: open it in another program, or re-copy it"
    return ItemResult("failed", [f"error: {_name(item)}: the worker crashed ({how}); {fix}"])


def _remote_failure(item: object, exc: BaseException) -> ItemResult:
    """An item that came back from the cluster without a result: its workers kept dying
    (:class:`pipeline.cluster.WorkerLost`), or its result could not be sent back."""
    if isinstance(exc, cluster.WorkerLost):
        fix = "the file may be corrupt, or the workers short of memory: see the workers' logs"
        return ItemResult("failed", [f"error: {_name(item)}: every worker running it died; {fix}"])
    return _unexpected(item, exc)


def _module(func: Callable) -> str:
    """The module a stage's item function (or a partial of it) comes from."""
    return getattr(func, "func", func).__module__


def isolated_map(
    func: Callable[[T], ItemResult], items: Iterable[T], desc: str, unit: str, out_dir: Path
) -> Iterator[ItemResult]:
    """``func`` over ``items`` in :func:`jobs` worker processes, one item at a time each
    (or on the Dask cluster of ``PIPELINE_SCHEDULER``: :mod:`pipeline.cluster`), results in
    input order.

    A crash of native code (a decoder's segfault) ends that item's worker only: the item
    comes back as a failed item naming the signal, a new worker takes the next one, and the
    others go on. Every other error is an ``error:`` line of its item (:func:`_guarded`).
    Workers come from :func:`_context`, as :func:`ordered_map`'s; ``func`` and the items
    must be picklable. Once every item has finished, the temporaries a dead
    worker left in ``out_dir`` (the folder the items write into) are removed: a retried
    item wrote its outputs whole.
    """
    yield from _isolated(func, list(items), desc, unit)
    for swept in sweep_temporaries(out_dir):
        report(f"removed {swept}, left by a worker that died part-way")


def _isolated(
    func: Callable[[T], ItemResult], items: list[T], desc: str, unit: str
) -> Iterator[ItemResult]:
    """:func:`isolated_map` without the sweep."""
    address = cluster.scheduler()
    if address is not None and items:
        guarded = functools.partial(_guarded, func)
        outcomes = cluster.cluster_map(address, guarded, items, desc, unit, _module(func))
        for item, outcome in zip(items, outcomes, strict=True):
            yield outcome if isinstance(outcome, ItemResult) else _remote_failure(item, outcome)
        return
    n = min(jobs(), len(items))
    if n == 0:
        return
    context = _context(func)
    bar = progress_bar(len(items), f"{desc} ({_jobs_said(n)})" if n > 1 else desc, unit)
    finished: dict[int, ItemResult] = {}
    workers: list[_Worker] = []
    front = 0
    try:
        for turn in range(len(items)):
            while turn not in finished:
                held_back = False  # an item waits for a core another stage holds
                for worker in [w for w in workers if w.item is None]:
                    if front < len(items):
                        slot = _core(workers)
                        held_back |= slot is None
                        if slot is not None and worker.hand(front, items[front], slot):
                            front += 1
                workers = [w for w in workers if w.item is not None or w.process.is_alive()]
                while not held_back and front < len(items) and len(workers) < n:
                    slot = _core(workers)
                    if slot is None:
                        held_back = True
                        break
                    workers.append(_Worker.start(context, func))
                    if workers[-1].hand(front, items[front], slot):
                        front += 1
                busy = [w for w in workers if w.item is not None]
                if not busy:  # every hand-out met a dead worker: start others
                    continue
                for worker in _answered(busy, 0.05 if held_back else None):
                    i = worker.item
                    finished[i] = worker.answer()
                    if finished[i] is None:  # the process died before it could answer
                        finished[i] = _crashed(items[i], worker.process.exitcode)
                        workers.remove(worker)
                    bar.update()
            yield finished.pop(turn)
    finally:
        for worker in workers:
            worker.stop()
        bar.close()


def _answered(busy: list[_Worker], timeout: float | None) -> list[_Worker]:
    """The busy workers that have answered (or died), once one has (or ``timeout``
    seconds have passed: then maybe none)."""
    ready = connection_wait([w.answers for w in busy], timeout)
    return [w for w in busy if w.answers in ready]


def _core(workers: list[_Worker]) -> cores.Slot | None:
    """The core for one more busy worker: the stage's own for the first, else one of the
    pool's (:func:`pipeline.cores.take_extra`), None if none is free now."""
    if not any(w.item is not None for w in workers):
        return cores.Slot(-1)
    return cores.take_extra()


def _jobs_said(n: int) -> str:
    """How a progress bar names its jobs: "2 jobs", or "up to 2 jobs" in a shared pool."""
    return f"up to {n} jobs" if cores.pool() is not None else f"{n} jobs"


@dataclass
class _Worker:
    """A worker process of :func:`isolated_map`: it runs the items it is handed one at a
    time (:func:`_serve`), so the imports and compiled code an item needs are loaded once
    per worker, not once per item; ``item`` is the index of the one it runs, None if idle.
    A native crash ends it and costs that item only; a new worker takes the next one."""

    process: multiprocessing.process.BaseProcess
    requests: Connection
    answers: Connection
    item: int | None = None
    slot: cores.Slot | None = None  # the core it holds while it runs an item

    @classmethod
    def start(cls, context, func: Callable[[T], ItemResult]) -> _Worker:
        take, requests = context.Pipe(duplex=False)
        answers, give = context.Pipe(duplex=False)
        process = context.Process(target=_serve, args=(func, take, give, os.getpid()))
        process.start()
        take.close()
        give.close()
        return cls(process, requests, answers)

    def hand(self, index: int, item: object, slot: cores.Slot) -> bool:
        """Give the worker an item to run on ``slot``'s core; False if it has died
        meanwhile (it is stopped, the core given back)."""
        try:
            self.requests.send(item)
        except OSError:  # a broken pipe: the process has gone
            slot.give_back()
            self.stop()
            return False
        self.item, self.slot = index, slot
        return True

    def _done(self) -> None:
        self.item = None
        if self.slot is not None:
            self.slot.give_back()
            self.slot = None

    def answer(self) -> ItemResult | None:
        """The result of its item, or None if the process died (it is stopped then)."""
        try:
            result = self.answers.recv()
        except EOFError:
            self.stop()
            return None
        self._done()
        return result

    def stop(self) -> None:
        """End the process: let an idle one finish, kill one still running an item."""
        if self.item is None and self.process.is_alive():
            try:
                self.requests.send(None)
            except OSError:
                pass
            self.process.join(timeout=5)
        if self.process.is_alive():
            self.process.kill()
        self.process.join()
        self._done()
        self.requests.close()
        self.answers.close()


def run_items(
    func: Callable[[T], ItemResult], items: Iterable[T], desc: str, unit: str, out_dir: Path
) -> tuple[Counter, list[tuple[np.ndarray, list[str]]]]:
    """A stage's items through :func:`isolated_map`: report each item's lines in input
    order; return how many items had each outcome, and the contact-sheet tiles in order."""
    outcomes: Counter = Counter()
    tiles = []
    for result in isolated_map(func, items, desc=desc, unit=unit, out_dir=out_dir):
        outcomes[result.outcome] += 1
        for message in result.messages:
            report(message)
        if result.tile is not None:
            tiles.append(result.tile)
    return outcomes, tiles
