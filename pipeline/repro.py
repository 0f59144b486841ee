"""Independent DVC stages run at the same time, so every core is busy (docs/reproducibility.md).

DVC 3 runs the stages of one ``dvc repro`` one after another, and a ``dvc repro`` of one
stage spends seconds starting, reading the project and recording before and after its
command. This module does what ``dvc repro`` does, in one process for the whole pipeline:
it holds the repository lock, asks DVC which stages changed, and runs each changed stage
and everything downstream of it once every stage upstream of it has succeeded, longest
remaining chain first, up to N commands at a time. For each stage it calls DVC's own steps
of ``dvc repro`` (skip it if nothing it depends on changed, remove its outputs, restore
them from the run cache when DVC has them, else run the command; then hash and cache the
outputs and write the stage's entry of ``dvc.lock``, several stages' entries in one write:
each write parses and dumps the whole file); only the command runs elsewhere, a
``python -m pipeline`` command in a child of :mod:`pipeline.preforked` (its imports done
once for all stages), any other in DVC's shell. The outputs and ``dvc.lock`` are those of
``dvc repro``, byte for byte (each stage's outputs do not depend on the number of worker
processes it is given, nor on the process that ran it).
"""

from __future__ import annotations

import json
import os
import shlex
import statistics
import subprocess
import tempfile
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

from pipeline import cores
from pipeline.atomic import write_json_atomic
from pipeline.checkout import dvc_environment
from pipeline.preforked import Preforked, ServerGone


@dataclass(frozen=True)
class Plan:
    """Stages to run: ``upstream[s]`` the stages ``s`` depends on (within the plan)."""

    upstream: dict[str, frozenset[str]]

    @property
    def stages(self) -> list[str]:
        return list(self.upstream)


def plan(
    upstream: dict[str, Iterable[str]], changed: Iterable[str], targets: Iterable[str] = ()
) -> Plan:
    """The stages a ``dvc repro [TARGET...]`` would run.

    Parameters
    ----------
    upstream
        Every stage → the stages whose outputs it depends on.
    changed
        Stages DVC reports as changed (their own dependencies, parameters, command or
        outputs differ from ``dvc.lock``).
    targets
        Restrict to these stages and what they depend on (all stages when empty).

    Returns
    -------
    The changed stages and every stage downstream of one, within the targets' closure.

    >>> p = plan({"a": [], "b": ["a"], "c": ["b"], "d": []}, changed=["b"])
    >>> sorted(p.upstream), sorted(p.upstream["c"])
    (['b', 'c'], ['b'])
    >>> plan({"a": [], "b": ["a"]}, changed=["a"], targets=["a"]).stages
    ['a']
    """
    upstream = {s: frozenset(deps) for s, deps in upstream.items()}
    unknown = [t for t in targets if t not in upstream]
    if unknown:
        raise KeyError(unknown[0])
    scope = set(upstream) if not targets else _closure(targets, upstream)
    run = _closure([s for s in changed if s in scope], _downstream(upstream)) & scope
    order = [s for s in upstream if s in run]
    return Plan({s: upstream[s] & run for s in order})


def _downstream(upstream: dict[str, Iterable[str]]) -> dict[str, list[str]]:
    """Every stage → the stages that depend on it (the edges of ``upstream`` reversed)."""
    downstream: dict[str, list[str]] = {s: [] for s in upstream}
    for s, deps in upstream.items():
        for d in deps:
            downstream[d].append(s)
    return downstream


def _closure(start: Iterable[str], edges: dict[str, Iterable[str]]) -> set[str]:
    seen, todo = set(), list(start)
    while todo:
        s = todo.pop()
        if s not in seen:
            seen.add(s)
            todo.extend(edges[s])
    return seen


def chain_lengths(p: Plan, seconds: dict[str, float] | None = None) -> dict[str, float]:
    """The longest chain from each stage to the end of the plan (itself included): the
    order in which ready stages start, so the long arms start first.

    A chain's length is the sum of its stages' ``seconds`` (how long each took the last time
    it ran, :func:`remembered_seconds`); a stage never timed counts as the median of the
    timed ones, or as 1 when none is (the number of stages on the chain).

    >>> p = plan({"a": [], "b": ["a"], "c": []}, changed=["a", "c"])
    >>> sorted(chain_lengths(p).items()), chain_lengths(p, {"a": 1.0, "b": 2.0, "c": 9.0})["c"]
    ([('a', 2.0), ('b', 1.0), ('c', 1.0)], 9.0)
    """
    known = [t for s, t in (seconds or {}).items() if s in p.upstream]
    default = statistics.median(known) if known else 1.0
    weight = {s: float((seconds or {}).get(s, default)) for s in p.upstream}
    downstream = _downstream(p.upstream)
    length: dict[str, float] = {}

    def visit(s: str) -> float:
        if s not in length:
            length[s] = weight[s] + max((visit(t) for t in downstream[s]), default=0.0)
        return length[s]

    for s in p.upstream:
        visit(s)
    return length


SECONDS_FILE = Path(".dvc") / "tmp" / "repro-seconds.json"
"""Where ``pipeline repro`` remembers how long each stage took (DVC's untracked tmp)."""


def remembered_seconds(root: Path) -> dict[str, float]:
    """Seconds each stage took the last time it ran in ``root`` (empty if never, or if the
    file is not what :func:`remember_seconds` writes)."""
    try:
        data = json.loads((root / SECONDS_FILE).read_text())
    except (OSError, ValueError):
        return {}
    if not isinstance(data, dict):
        return {}
    return {str(k): float(v) for k, v in data.items() if isinstance(v, (int, float)) and v >= 0}


def remember_seconds(root: Path, seconds: dict[str, float]) -> None:
    """Add ``seconds`` to what :func:`remembered_seconds` gives (written atomically)."""
    path = root / SECONDS_FILE
    if not path.parent.is_dir():
        return
    merged = {**remembered_seconds(root), **{s: round(t, 2) for s, t in seconds.items()}}
    write_json_atomic(path, merged)


class Running(Protocol):
    """A started stage command: :class:`subprocess.Popen` or a :class:`pipeline.preforked.Child`."""

    returncode: int | None

    def poll(self) -> int | None: ...


@dataclass
class Outcome:
    """What a run of a plan did: seconds per stage run, stages found up to date when their
    turn came (nothing they depend on changed, or restored from DVC's run cache), stages
    that failed, stages not run because one upstream failed."""

    seconds: dict[str, float] = field(default_factory=dict)
    unchanged: list[str] = field(default_factory=list)
    failed: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)


def run_plan(
    p: Plan,
    jobs: int,
    launch: Callable[[str, int, Path], Running | str],
    say: Callable[[str], None],
    log_dir: Path,
    finish: Callable[[str], None] = lambda stage: None,
    pool: Path | None = None,
    seconds: dict[str, float] | None = None,
    idle: Callable[[], None] = lambda: None,
) -> Outcome:
    """Run the plan's stages, up to ``jobs`` at a time, each once all its upstream succeeded.

    ``launch(stage, stage_jobs, log_path)`` starts one stage writing its output to
    ``log_path`` with up to ``stage_jobs`` worker processes, or answers why nothing needs
    to run (the stage is done). With ``pool`` (a :mod:`pipeline.cores` pool of ``jobs``
    slots) each running stage holds one slot and its workers take the free ones, so a
    stage uses the cores the others leave free, whenever they do; a stage ready to start
    goes first. ``finish(stage)`` records a stage whose command succeeded; a
    :class:`StageError` it raises fails the stage. ``say`` receives the progress lines and
    each finished stage's output. A failed stage's downstream stages are not run; the
    others are. ``idle()`` is called while every stage that can run is running (the
    loop's own bookkeeping then delays no stage's start).
    """
    priority = chain_lengths(p, seconds)
    waiting = sorted(p.upstream, key=lambda s: (-priority[s], p.stages.index(s)))
    done: set[str] = set()
    running: dict[str, tuple[Running, float, Path, cores.Slot]] = {}
    # The slots of stages that just ended, kept for the next ready stage: given back while
    # the stage is recorded, a running stage's worker would take it first.
    spare: list[cores.Slot] = []
    outcome = Outcome()
    total = len(waiting)
    while waiting or running:
        blocked = [s for s in waiting if p.upstream[s] & set(outcome.failed + outcome.skipped)]
        for s in blocked:
            waiting.remove(s)
            outcome.skipped.append(s)
            say(f"[{_count(outcome, total)}/{total}] {s}: not run (a stage upstream failed)")
        ready = [s for s in waiting if p.upstream[s] <= done]
        while ready and len(running) < jobs:
            if spare:
                slot = spare.pop()
            else:
                slot = cores.take(pool, ready_first=False) if pool else cores.Slot(-1)
            if slot is None:  # a stage's worker holds it: ask the stages to give it back
                break
            s = ready.pop(0)
            waiting.remove(s)
            log = log_dir / f"{s.replace('@', '_')}.log"
            start = time.perf_counter()
            try:
                process = launch(s, jobs, log)
            except StageError as exc:
                slot.give_back()
                outcome.failed.append(s)
                say(f"[{_count(outcome, total)}/{total}] {s}: FAILED: {exc}")
                break
            if isinstance(process, str):
                spare.append(slot)
                done.add(s)
                outcome.unchanged.append(s)
                say(f"[{_count(outcome, total)}/{total}] {s}: {process}")
                ready = [s for s in waiting if p.upstream[s] <= done]
                continue
            running[s] = (process, start, log, slot)
            say(f"[{_count(outcome, total)}/{total}] {s}: started")
        while spare:  # no stage to start: the running stages' workers may take them
            spare.pop().give_back()
        starved = bool(ready) and len(running) < jobs  # a ready stage waits for a core
        if pool:
            cores.mark_waiting(pool, starved)
        if not running:  # every stage left was downstream of a failure, or just done
            if starved:  # the last workers of a stage that ended are giving cores back
                time.sleep(0.02)
            continue
        if not starved:
            idle()
        finished = _wait_any(running, 0.02 if starved else None)
        if finished is None:  # try the waiting stage again
            continue
        process, start, log, slot = running.pop(finished)
        spare.append(slot)
        say(_readable(log.read_text(errors="replace")).rstrip())
        log.unlink()
        verdict = f"FAILED (exit {process.returncode})"
        if process.returncode == 0:
            try:
                finish(finished)
                verdict = "done"
            except StageError as exc:
                verdict = f"FAILED ({exc})"
        seconds = time.perf_counter() - start
        if verdict == "done":
            done.add(finished)
            outcome.seconds[finished] = seconds
        else:
            outcome.failed.append(finished)
        say(f"[{_count(outcome, total)}/{total}] {finished}: {verdict} in {seconds:.1f} s")
    return outcome


class StageError(Exception):
    """A stage that cannot run or be recorded (DVC's reason as the message)."""


def _count(outcome: Outcome, total: int) -> str:
    n = len(outcome.seconds) + len(outcome.unchanged) + len(outcome.failed)
    n += len(outcome.skipped)
    return f"{n:{len(str(total))}d}"


def _wait_any(
    running: dict[str, tuple[Running, float, Path, cores.Slot]], timeout: float | None
) -> str | None:
    """The first of the running stages to end (polled every 20 ms), None if none has
    after ``timeout`` seconds."""
    deadline = None if timeout is None else time.perf_counter() + timeout
    while True:
        for s, (process, *_) in running.items():
            if process.poll() is not None:
                return s
        if deadline is not None and time.perf_counter() >= deadline:
            return None
        time.sleep(0.02)


def _readable(log: str) -> str:
    """A captured stage's output as lines: of a progress bar redrawn with ``\\r``, the last
    state only."""
    return "\n".join(line.rsplit("\r", 1)[-1] for line in log.splitlines() if line.strip())


LOCK_WRITE_SECONDS = 15.0
"""While stages run, ``dvc.lock`` is written at most this often (and once at the end)."""

PIPELINE_COMMAND = ("python", "-m", "pipeline")
"""How a stage's command starts when :mod:`pipeline.preforked` may run it."""


class Project:
    """A DVC project opened once, its repository lock held until :meth:`close`: its stages,
    which changed, and the steps ``dvc repro`` takes for one stage around its command.

    Parameters
    ----------
    root
        The project's folder (``dvc.yaml``).
    """

    def __init__(self, root: Path):
        from dvc.repo import Repo, lock_repo

        self.repo = Repo(str(root))
        self.unwritten: list = []  # recorded stages whose dvc.lock entries are not written
        self.written_at = time.perf_counter()
        self._lock = lock_repo(self.repo)
        self._lock.__enter__()
        try:
            graph = self.repo.index.graph  # edges: stage → the stages it depends on
            self.stages = {s.addressing: s for s in graph}
            self.upstream = {
                s.addressing: [d.addressing for d in graph.successors(s)] for s in graph
            }
            self.changed = list(self.repo.status())
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        """Release the lock and the repository."""
        self._lock.__exit__(None, None, None)
        self.repo.close()

    def prepare(self, name: str) -> tuple[str | None, str]:
        """Before a stage's command (``dvc repro``'s steps): its command, its non-persistent
        outputs removed; or None and why it need not run (nothing it depends on changed,
        or DVC restored its outputs from the run cache, recorded)."""
        from dvc.exceptions import DvcException
        from dvc.stage.cache import RunCacheNotFoundError

        stage = self.stages[name]
        try:
            if stage.frozen:
                return None, "frozen: not run"
            if not stage.changed():
                return None, "unchanged"
            stage.remove_outs(ignore_remove=False, force=False)
            try:
                self.repo.stage_cache.restore(stage)
            except RunCacheNotFoundError:
                stage.save_deps()
                return _command(stage), ""
            self.record(name)
            return None, "outputs restored from DVC's run cache"
        except DvcException as exc:
            raise StageError(_first_line(exc)) from None

    def record(self, name: str) -> None:
        """After a stage's command succeeded: hash and cache its outputs, save its run-cache
        entry (``dvc repro``'s steps); its entry of ``dvc.lock`` waits for
        :meth:`write_lock`."""
        from dvc.exceptions import DvcException

        stage = self.stages[name]
        try:
            uncached = any(not o.use_cache for o in stage.outs if not (o.is_metric or o.is_plot))
            stage.save(run_cache=not uncached)
            stage.commit()
        except DvcException as exc:
            raise StageError(_first_line(exc)) from None
        self.unwritten.append(stage)

    def write_lock(self, older_than: float = 0.0) -> None:
        """Write the ``dvc.lock`` entries of the stages recorded since the last write, in
        the order they were recorded (``dvc repro``'s last step). DVC parses and dumps the
        whole file for every write, with ruamel's pure-Python round trip (≈ 0.3 s for the
        sample's), so with ``older_than`` nothing is written until that many seconds have
        passed since the last write."""
        from dvc.exceptions import DvcException

        if not self.unwritten or time.perf_counter() - self.written_at < older_than:
            return
        by_file: dict[str, list] = {}
        for stage in self.unwritten:
            by_file.setdefault(stage.dvcfile.path, []).append(stage)
        try:
            for stages in by_file.values():
                stages[0].dvcfile.dump_stages(stages, update_pipeline=False)
        except DvcException as exc:
            raise StageError(f"dvc.lock not written: {_first_line(exc)}") from None
        self.unwritten = []
        self.written_at = time.perf_counter()


def _first_line(exc: Exception) -> str:
    return str(exc).splitlines()[0] if str(exc) else type(exc).__name__


def shell() -> list[str]:
    """The shell DVC runs a stage's command in, with its options (``$SHELL``, else sh)."""
    from dvc.stage.run import _make_cmd, get_executable

    return _make_cmd(get_executable(), "")[:-1]


def pipeline_command(command: str) -> str | None:
    """The ``python -m pipeline`` command a stage runs when :mod:`pipeline.preforked` may run
    it: ``command`` is one line of words, no pipes, redirections, ``;`` or ``&&``, starting
    ``python -m pipeline NAME``. None for any other command (it runs in :func:`shell`).

    >>> pipeline_command("python -m pipeline mask a*.exr --out 'b c'")
    'mask'
    >>> pipeline_command("python -m pipeline mask a*.exr > out")
    >>> pipeline_command("dvc --version")
    """
    lexer = shlex.shlex(command, posix=True, punctuation_chars=True)
    lexer.whitespace_split = True
    try:
        words = list(lexer)
    except ValueError:  # an unclosed quote: the shell will say so
        return None
    if "\n" in command.strip() or tuple(words[:3]) != PIPELINE_COMMAND or len(words) < 4:
        return None
    if any(all(c in lexer.punctuation_chars for c in w) for w in words):
        return None
    return words[3]


def pipeline_arguments(command: str, cwd: Path, env: dict[str, str]) -> list[str]:
    """The arguments after ``python -m pipeline`` of a :func:`pipeline_command`, words split,
    variables and globs expanded by :func:`shell` in ``cwd`` with ``env``, as DVC's run
    would."""
    rest = command.split("pipeline", 1)[1]
    expanded = subprocess.run(
        [*shell(), f'printf "%s\\0" {rest}'], cwd=cwd, env=env, capture_output=True, check=True
    )
    return [os.fsdecode(a) for a in expanded.stdout.split(b"\0")[:-1]]


def shell_lines(command: str) -> str:
    """A stage command of one or more lines for one :func:`shell`: each line in its own
    subshell, stopping at the first that fails (DVC runs each line as its own shell)."""
    return " && ".join(f"( {line} )" for line in command.splitlines() if line.strip())


def preloaded_modules(commands: Iterable[str]) -> list[str]:
    """What :mod:`pipeline.preforked` imports for ``commands``: each command's module and
    every ``pipeline`` module it may import, with the libraries they import."""
    from pipeline.code_fingerprint import command_files

    files = sorted({f for c in commands for f in command_files(c)})
    return [
        f.removesuffix("/__init__.py").removesuffix(".py").replace("/", ".")
        for f in files
        if f.endswith(".py") and f != "pipeline/__main__.py"
    ]


def repro(root: Path, targets: list[str], jobs: int, say: Callable[[str], None]) -> Outcome:
    """Bring the DVC pipeline in ``root`` (or the ``targets`` and what they depend on) up to
    date with up to ``jobs`` stage commands at a time."""
    from pipeline.cli import COMMANDS

    project = Project(root)
    try:
        p = plan(project.upstream, project.changed, targets)
        if not p.stages:
            say("Data and pipelines are up to date.")
            return Outcome()
        say(f"{len(p.stages)} of {len(project.upstream)} stages to run, up to {jobs} at a time")
        commands = {pipeline_command(_command(project.stages[s])) for s in p.stages}
        with (
            Preforked(preloaded_modules(commands & set(COMMANDS)), root) as server,
            tempfile.TemporaryDirectory(prefix="repro-") as scratch,
        ):
            logs = Path(scratch) / "logs"
            logs.mkdir()
            pool = cores.make_pool(Path(scratch) / "cores", jobs)

            def launch(stage: str, stage_jobs: int, log: Path) -> Running | str:
                command, why = project.prepare(stage)
                if command is None:
                    return why
                env = dvc_environment(
                    PIPELINE_JOBS=str(stage_jobs),
                    PIPELINE_CORES=str(pool),
                    DVC_ROOT=str(root),
                    DVC_STAGE=stage,
                )
                if pipeline_command(command) in COMMANDS:
                    try:
                        argv = pipeline_arguments(command, root, env)
                    except subprocess.CalledProcessError as exc:
                        raise StageError(f"the shell cannot read its command: {command}") from exc
                    try:
                        return server.launch(argv, env, root, log)
                    except ServerGone as exc:
                        raise StageError(f"{exc}: run python -m pipeline repro again") from None
                with open(log, "wb") as out:
                    return subprocess.Popen(
                        [*shell(), shell_lines(command)],
                        cwd=root,
                        env=env,
                        stdin=subprocess.DEVNULL,
                        stdout=out,
                        stderr=subprocess.STDOUT,
                    )

            timed = remembered_seconds(root)
            try:
                outcome = run_plan(
                    p,
                    jobs,
                    launch,
                    say,
                    logs,
                    project.record,
                    pool,
                    timed,
                    idle=lambda: project.write_lock(older_than=LOCK_WRITE_SECONDS),
                )
            finally:  # interrupted too: what finished is in dvc.lock
                project.write_lock()
            remember_seconds(root, outcome.seconds)
            return outcome
    finally:
        project.close()


def _command(stage) -> str:
    """A DVC stage's command as text, one line per command."""
    return stage.cmd if isinstance(stage.cmd, str) else "\n".join(stage.cmd)
