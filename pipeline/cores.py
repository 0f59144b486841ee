"""Cores shared by the stages one ``pipeline repro`` runs at the same time (a job server).

A stage's number of worker processes is fixed when it starts, but what the other stages
need changes while it runs: the long stage that started beside three short ones should
take their cores once they end. ``pipeline repro`` makes a pool of one slot per core
(files in a folder named by ``PIPELINE_CORES``) and holds one slot for each stage it runs;
a stage's worker takes another slot for each item it runs beside the stage's first, and
gives it back when that item ends (:mod:`pipeline.parallel`). So the processes at work
never outnumber the cores, and none idles while a stage has items waiting. A slot is an
exclusive ``flock`` on its file: the kernel gives it back when the process holding it
ends, however it ends. While ``pipeline repro`` has a stage ready to start and no slot for
it, it marks the pool ``waiting`` and the stages take no more slots, so ready stages
start first (longest chain first, :mod:`pipeline.repro`).

Without ``PIPELINE_CORES`` (a stage run by ``dvc repro`` or by hand) nothing is shared: a
stage uses its ``PIPELINE_JOBS`` workers. Which process runs an item never changes what it
writes, so neither does the pool.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

ENVIRONMENT = "PIPELINE_CORES"
"""The environment variable naming the pool's folder."""

WAITING = "waiting"
"""The file that says a stage is ready to start and waits for a slot."""


class Slot:
    """One core, held until :meth:`give_back` (or until this process ends)."""

    def __init__(self, fd: int):
        self.fd = fd

    def give_back(self) -> None:
        """Free the core for another process."""
        if self.fd >= 0:
            os.close(self.fd)  # closing the only descriptor releases the flock
            self.fd = -1


def make_pool(folder: Path, cores: int) -> Path:
    """A pool of ``cores`` slots in ``folder`` (created); returns the folder."""
    folder.mkdir(parents=True, exist_ok=True)
    for k in range(cores):
        (folder / f"slot-{k}").touch()
    return folder


def pool() -> Path | None:
    """The pool this process shares (``PIPELINE_CORES``), None if none."""
    value = os.environ.get(ENVIRONMENT, "").strip()
    return Path(value) if value else None


def take(folder: Path, ready_first: bool = True) -> Slot | None:
    """A free slot of the pool in ``folder``, or None now (does not wait). With
    ``ready_first``, None also while a stage waits to start (:data:`WAITING`)."""
    if ready_first and (folder / WAITING).exists():
        return None
    for path in sorted(folder.glob("slot-*")):
        fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            continue
        return Slot(fd)
    return None


def take_extra() -> Slot | None:
    """For a stage's worker beside its first: a slot of this process's pool, None if
    none is free now; without a pool, a slot that holds nothing (never refused)."""
    folder = pool()
    if folder is None:
        return Slot(-1)
    return take(folder)


def mark_waiting(folder: Path, waiting: bool) -> None:
    """Say that a stage is (or no longer is) ready to start and waits for a slot."""
    marker = folder / WAITING
    if waiting:
        marker.touch()
    else:
        marker.unlink(missing_ok=True)
