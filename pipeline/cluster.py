"""Stage work on a Dask cluster: ``PIPELINE_SCHEDULER`` (docs/cluster.md).

``PIPELINE_SCHEDULER`` is an environment variable, like ``PIPELINE_JOBS``, because it
changes where a stage's items run, never what the stage writes:

- unset: local processes (:mod:`pipeline.parallel`);
- ``tcp://HOST:PORT``: a running Dask scheduler and its workers (``distributed.Client``);
- ``local:N``: a ``distributed.LocalCluster`` of N worker processes, started for the stage.

Items run as Dask tasks, one at a time per worker thread; results come back here in input
order, so what a stage assembles from them is the same as on one machine. A worker that
dies running an item (killed, out of memory, a decoder's segfault) is restarted by its
nanny and the scheduler runs the item again elsewhere, up to
``distributed.scheduler.allowed-failures`` times; an item given up that way runs once
more on its own (Dask also counts a death against the items queued on that worker), and
only then comes back as :class:`WorkerLost`. A scheduler that cannot be reached, or goes
away, or workers that cannot import the project, stop the stage with one
:class:`~pipeline.errors.InputError`.
"""

from __future__ import annotations

import hashlib
import logging
import os
import re
import socket
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TypeVar

from pipeline.errors import InputError
from pipeline.progress import progress_bar

T = TypeVar("T")
R = TypeVar("R")

VARIABLE = "PIPELINE_SCHEDULER"
CONNECT_TIMEOUT_S = 10.0
"""How long to wait for the scheduler to answer, and for its first worker to join."""

ADDRESS = re.compile(r"^(tcp|tls)://[^\s:/]+:\d{1,5}$")
LOCAL = re.compile(r"^local:([1-9]\d{0,3})$")
FIX = f"start it (dask scheduler), check the address, or unset {VARIABLE}"


class WorkerLost(Exception):
    """Every worker that ran this item died while running it (docs/cluster.md, faults)."""


def scheduler() -> str | None:
    """``PIPELINE_SCHEDULER``, checked: a scheduler's address, ``local:N``, or None (unset).

    >>> os.environ[VARIABLE] = "tcp://127.0.0.1:8786"; scheduler()
    'tcp://127.0.0.1:8786'
    >>> os.environ[VARIABLE] = "127.0.0.1"; scheduler()
    Traceback (most recent call last):
    pipeline.errors.InputError: PIPELINE_SCHEDULER='127.0.0.1': neither tcp://HOST:PORT nor \
local:N; give a Dask scheduler's address (tcp://127.0.0.1:8786), local:2, or unset it
    >>> del os.environ[VARIABLE]; scheduler() is None
    True
    """
    value = os.environ.get(VARIABLE, "").strip()
    if not value:
        return None
    if ADDRESS.match(value) or LOCAL.match(value):
        return value
    raise InputError(
        f"{VARIABLE}={value!r}",
        "neither tcp://HOST:PORT nor local:N",
        "give a Dask scheduler's address (tcp://127.0.0.1:8786), local:2, or unset it",
    )


@contextmanager
def _client(address: str, module: str, folder: str) -> Iterator[Any]:
    """A ``distributed.Client`` of ``address`` whose workers can import ``module`` and see
    ``folder``."""
    import distributed

    _quiet()
    local = LOCAL.match(address)
    cluster = None
    try:
        if local:
            cluster = distributed.LocalCluster(
                n_workers=int(local.group(1)),
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address="127.0.0.1:0",
                silence_logs=logging.CRITICAL,
            )
            client = distributed.Client(cluster)
        else:
            _listening(address)
            client = distributed.Client(address, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError) as exc:
        if cluster is not None:
            cluster.close()
        problem = f"no Dask scheduler answers ({exc})"
        raise InputError(f"{VARIABLE}={address}", problem, FIX) from None
    try:
        _check_workers(client, address, module, folder)
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _listening(address: str) -> None:
    """Raise ``OSError`` at once where nothing listens at ``address``'s host and port: the
    client retries a refused connection for the whole ``CONNECT_TIMEOUT_S`` first."""
    host, port = address.split("://", 1)[1].rsplit(":", 1)
    with socket.create_connection((host, int(port)), timeout=CONNECT_TIMEOUT_S):
        pass


def _quiet() -> None:
    """Silence Dask's logs in the stage's process: a lost scheduler is one ``error:`` line,
    not the client's reconnection tracebacks (the workers' own logs keep everything)."""
    names = [n for n in logging.root.manager.loggerDict if n.split(".")[0] in QUIET]
    for name in [*QUIET, *names]:
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)


QUIET = ("distributed", "tornado", "asyncio")


def _check_workers(client: Any, address: str, module: str, folder: str) -> None:
    """Wait for a worker; fail if any worker cannot import ``module`` or see ``folder``."""
    where = f"{VARIABLE}={address}"
    try:
        client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError):
        fix = "start one: dask worker ADDRESS"
        raise InputError(where, "the scheduler has no workers", fix) from None
    # ``exec`` is a builtin, so the probe itself needs nothing of the project to unpickle.
    answers = client.run(exec, f"import {module}", on_error="return")
    for worker, answer in sorted(answers.items()):
        if isinstance(answer, BaseException):
            said = f"{type(answer).__name__}: {answer}"
            fix = "start the workers where the project is installed (docs/cluster.md)"
            raise InputError(where, f"worker {worker} cannot import {module} ({said})", fix)
    here = code_digest()
    for worker, answer in sorted(client.run(code_digest, on_error="return").items()):
        if answer != here:
            fix = "restart the workers from this checkout (a worker keeps the code it started with)"
            raise InputError(where, f"worker {worker} runs other code of the pipeline", fix)
    for worker, answer in sorted(client.run(os.stat, folder, on_error="return").items()):
        if isinstance(answer, BaseException):
            fix = "mount the project at the same path on every worker (docs/cluster.md)"
            raise InputError(where, f"worker {worker} does not see {folder}", fix)


def code_digest() -> str:
    """sha256 of the pipeline's own source files: a worker must run the code the stage does."""
    digest = hashlib.sha256()
    root = Path(__file__).parent
    for path in sorted(root.rglob("*.py")):
        digest.update(f"{path.relative_to(root)}\0".encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _on_worker(folder: str, func: Callable[[T], R], item: T) -> R:
    """``func(item)`` in a Dask worker, from the stage's working folder ``folder`` (the
    relative paths of a stage's items are relative to it); any pool the item starts
    itself runs in the worker."""
    os.environ["PIPELINE_JOBS"] = "1"
    os.environ.pop(VARIABLE, None)
    os.chdir(folder)
    return func(item)


def cluster_map(
    address: str, func: Callable[[T], R], items: list[T], desc: str, unit: str, module: str
) -> Iterator[R | WorkerLost | BaseException]:
    """``func`` over ``items`` on the cluster ``address``, in input order, with a progress bar.

    Yields each item's result, or the exception it raised (a :class:`WorkerLost` when
    its workers kept dying); the caller decides what an exception means. The scheduler
    going away stops the map with an :class:`InputError`. ``func`` must be importable on
    the workers (a module-level function, or a :func:`functools.partial` of one), and
    ``module`` (the stage's) importable there: a worker that cannot import it stops the map
    before any item runs.
    """
    import distributed

    folder = os.getcwd()
    with _client(address, module, folder) as client:
        run = uuid.uuid4().hex[:8]
        futures = [
            client.submit(_on_worker, folder, func, item, key=f"{desc}-{run}-{i}", pure=False)
            for i, item in enumerate(items)
        ]
        index = {future.key: i for i, future in enumerate(futures)}
        bar = progress_bar(len(items), f"{desc} (Dask, {address})", unit)
        finished: set[int] = set()
        turn = 0
        try:
            for future in distributed.as_completed(futures):
                finished.add(index[future.key])
                bar.update()
                while turn in finished:
                    outcome = _outcome(futures[turn], address)
                    if isinstance(outcome, WorkerLost):
                        # Dask counts a worker's death against every item queued on it
                        # too: an item gets a run of its own before it is blamed.
                        again = client.submit(
                            _on_worker, folder, func, items[turn], key=f"{desc}-{run}-{turn}-alone"
                        )
                        distributed.wait([again])
                        outcome = _outcome(again, address)
                    yield outcome
                    futures[turn] = None  # release its result on the cluster
                    turn += 1
        finally:
            bar.close()
            client.cancel([f for f in futures if f is not None])


def _outcome(future: Any, address: str) -> Any:
    """A finished future's result, or the exception its item raised; a future cancelled
    under us means the scheduler went away."""
    import concurrent.futures

    import distributed

    lost = InputError(f"{VARIABLE}={address}", "the scheduler went away while the stage ran", FIX)
    if future.status == "cancelled":
        raise lost
    try:
        return future.result()
    except distributed.scheduler.KilledWorker as exc:
        return WorkerLost(str(exc))
    except concurrent.futures.CancelledError:
        raise lost from None
    except Exception as exc:
        return exc
