"""Stage commands forked from one process that imported their code once (docs/reproducibility.md).

A ``python -m pipeline COMMAND`` stage spends 1–2.5 s importing numpy, SciPy, OpenCV,
colour-science and numba's compiled code before it does anything; over the sample's
stages that is a large share of a build. :class:`Preforked` starts one server process that
imports the stages' modules, then forks one child per stage command: the child has
everything imported already, sets the stage's environment and working folder, writes its
output to the stage's log and runs :func:`pipeline.cli.main` on the command's arguments,
as ``python -m pipeline`` would. The server never runs stage code itself, never starts a
thread or a pool, so each child starts from the same clean state: what a stage writes
does not depend on which process ran it (the suite builds the sample once this way and
once by ``dvc repro``, and compares every byte).

The protocol is JSON lines: the parent writes ``{"id", "argv", "env", "cwd", "log"}`` (and
``"errors"``, a file for stderr apart from ``log``) on the server's stdin, the server
answers ``{"id", "pid"}`` once the child is forked and ``{"id", "returncode"}`` when it
ends. The server ends its children and itself when its stdin closes (the parent ended,
however it ended).
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import importlib
import json
import os
import select
import signal
import subprocess
import sys
import time
import traceback
from collections.abc import Iterable
from pathlib import Path


class ServerGone(RuntimeError):
    """The server process ended (killed, out of memory): no more commands can start."""


class Child:
    """A stage command running in a child of the server, with :class:`subprocess.Popen`'s
    ``poll``, ``returncode`` and ``pid``, as :func:`pipeline.repro.run_plan` waits on."""

    def __init__(self, server: Preforked, ident: int):
        self.server, self.ident = server, ident
        self.pid: int | None = None
        self.returncode: int | None = None

    def poll(self) -> int | None:
        """The exit code once the command has ended, else None (does not block)."""
        if self.returncode is None:
            self.server.collect()
        return self.returncode

    def wait(self, timeout: float) -> int:
        """The exit code, once the command has ended within ``timeout`` seconds (else
        :class:`subprocess.TimeoutExpired`; the command goes on)."""
        deadline = time.monotonic() + timeout
        while self.poll() is None:
            left = deadline - time.monotonic()
            if left <= 0:
                raise subprocess.TimeoutExpired(f"stage server child {self.ident}", timeout)
            self.server.collect(wait=left)
        return self.returncode


class Preforked:
    """The server process: ``launch`` forks one child per command.

    Parameters
    ----------
    modules
        Modules to import once in the server (a module that fails to import is left out:
        the child imports it itself and reports what goes wrong, as a fresh process would).
    cwd
        The server's working folder (the DVC project).
    """

    def __init__(self, modules: Iterable[str], cwd: Path):
        self.process = subprocess.Popen(
            [sys.executable, "-c", "from pipeline.preforked import serve; serve()", *modules],
            cwd=cwd,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
        )
        self.children: dict[int, Child] = {}
        self.next_ident = 0
        self._pending = b""  # answers read from the pipe, not yet a whole line

    def launch(
        self, argv: list[str], env: dict[str, str], cwd: Path, log: Path, errors: Path | None = None
    ) -> Child:
        """Run ``python -m pipeline ARGV`` in a new child with environment ``env`` in
        ``cwd``, its output written to ``log`` (its stderr to ``errors`` if given, else to
        ``log`` as well)."""
        child = Child(self, self.next_ident)
        self.children[child.ident] = child
        self.next_ident += 1
        request = {"id": child.ident, "argv": argv, "env": env, "cwd": str(cwd), "log": str(log)}
        if errors is not None:
            request["errors"] = str(errors)
        try:
            self.process.stdin.write(json.dumps(request).encode() + b"\n")
            self.process.stdin.flush()
        except BrokenPipeError:
            raise self._gone() from None
        while child.pid is None:
            self._take(None)
        return child

    def collect(self, wait: float = 0.0) -> None:
        """Take every answer the server has written so far, waiting up to ``wait`` seconds
        for one. If the server has ended, every child still running ended with it
        (SIGKILL)."""
        try:
            self._take(wait)
        except ServerGone:
            for child in self.children.values():
                child.returncode = -signal.SIGKILL
            self.children.clear()

    def _take(self, wait: float | None) -> None:
        """Read what the pipe holds and apply every whole answer line; with ``wait`` (s, or
        None: as long as it takes) above 0, wait for something and stop after one read.
        Raw reads with a buffer of our own: a buffered reader could keep a line the pipe
        no longer signals."""
        fd = self.process.stdout.fileno()
        while select.select([fd], [], [], wait)[0]:
            chunk = os.read(fd, 1 << 16)
            if not chunk:
                raise self._gone()
            self._pending += chunk
            *lines, self._pending = self._pending.split(b"\n")
            for line in lines:
                self._apply(json.loads(line))
            if wait != 0:
                return

    def _gone(self) -> ServerGone:
        return ServerGone(f"the stage server ended (exit {self.process.wait()})")

    def _apply(self, answer: dict) -> None:
        child = self.children[answer["id"]]
        if "pid" in answer:
            child.pid = answer["pid"]
        else:
            child.returncode = answer["returncode"]
            del self.children[child.ident]

    def close(self) -> None:
        """End the server, and with it any child still running."""
        with contextlib.suppress(BrokenPipeError):
            self.process.stdin.close()
        self.process.wait()

    def __enter__(self) -> Preforked:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def serve() -> None:
    """The server's loop: import the modules named on the command line, then fork a child
    per request on stdin and report each child's end; on end of input, end the children."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl+C reaches the children; stdin ends us
    for name in sys.argv[1:]:
        with contextlib.suppress(Exception):
            importlib.import_module(name)
    requests, answers = sys.stdin.buffer, sys.stdout
    children: dict[int, int] = {}  # pid → request id
    pending = b""
    while True:
        ready = select.select([requests], [], [], 0.02 if children else None)[0]
        if ready:
            chunk = os.read(requests.fileno(), 1 << 16)
            if not chunk:
                break
            pending += chunk
            while b"\n" in pending:
                line, pending = pending.split(b"\n", 1)
                request = json.loads(line)
                pid = os.fork()
                if pid == 0:
                    _child(request)  # never returns
                children[pid] = request["id"]
                answers.write(json.dumps({"id": request["id"], "pid": pid}) + "\n")
                answers.flush()
        while children:
            pid, status = os.waitpid(-1, os.WNOHANG)
            if pid == 0:
                break
            code = os.waitstatus_to_exitcode(status)
            answers.write(json.dumps({"id": children.pop(pid), "returncode": code}) + "\n")
            answers.flush()
    for pid in children:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGTERM)
    for pid in children:
        with contextlib.suppress(ChildProcessError):
            os.waitpid(pid, 0)


def _end_with_the_server() -> None:
    """Have the kernel kill this child if the server ends first (Linux's
    ``PR_SET_PDEATHSIG``; no thread, so the stage may still fork its workers)."""
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() == 1:  # the server ended before the call
        os._exit(1)


PR_SET_PDEATHSIG = 1
"""prctl(2): the signal this process gets when its parent ends."""


def _child(request: dict) -> None:
    """In the forked child: become the stage command, run it, exit with its code."""
    code = 1
    try:
        _end_with_the_server()
        signal.signal(signal.SIGINT, signal.default_int_handler)
        os.close(0)
        os.open(os.devnull, os.O_RDONLY)  # fd 0: no input, like DVC's stages under repro
        flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC
        log = os.open(request["log"], flags, 0o644)
        errors = os.open(request["errors"], flags, 0o644) if "errors" in request else log
        os.dup2(log, 1)
        os.dup2(errors, 2)
        for fd in {log, errors}:
            os.close(fd)
        sys.stdout = open(1, "w", encoding="utf-8", errors="backslashreplace", closefd=False)
        sys.stderr = open(2, "w", encoding="utf-8", errors="backslashreplace", closefd=False)
        os.chdir(request["cwd"])
        sys.path[0] = request["cwd"]  # as python -m pipeline puts its folder first
        os.environ.clear()
        os.environ.update(request["env"])
        sys.argv = [sys.executable, *request["argv"]]
        from pipeline.cli import main

        code = main(request["argv"])
    except SystemExit as exc:  # argparse's usage errors, a command's own exit
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except BaseException:  # what python -m pipeline would print: the traceback
        traceback.print_exc()
        code = 1
    finally:
        with contextlib.suppress(BaseException):
            atexit._run_exitfuncs()
            sys.stdout.flush()
            sys.stderr.flush()
        os._exit(code)
