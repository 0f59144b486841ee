"""Independent DVC stages run at the same time, so every core is busy (docs/reproducibility.md).

DVC 3 runs the stages of one ``dvc repro`` one after another. It does support separate
``dvc repro`` processes on independent arms of the graph in one workspace: each holds the
repository lock only while it reads the stage and while it records the outputs, not while the
command runs, and ``--wait-for-lock`` makes it wait for that lock instead of failing. This
module plans which stages need to run (DVC's own status: a changed stage and everything
downstream of it) and launches each as ``dvc --wait-for-lock repro --single-item STAGE`` once
every stage upstream of it has succeeded, longest remaining chain first. The outputs are the
files ``dvc repro`` writes, byte for byte (each stage's outputs do not depend on the number of
worker processes it is given).
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

from pipeline.checkout import dvc_environment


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
    downstream: dict[str, set[str]] = {s: set() for s in upstream}
    for s, deps in upstream.items():
        for d in deps:
            downstream[d].add(s)
    run = _closure([s for s in changed if s in scope], downstream) & scope
    order = [s for s in upstream if s in run]
    return Plan({s: upstream[s] & run for s in order})


def _closure(start: Iterable[str], edges: dict[str, Iterable[str]]) -> set[str]:
    seen, todo = set(), list(start)
    while todo:
        s = todo.pop()
        if s not in seen:
            seen.add(s)
            todo.extend(edges[s])
    return seen


def chain_lengths(p: Plan) -> dict[str, int]:
    """Stages on the longest chain from each stage to the end of the plan (itself included):
    the order in which ready stages start, so the long arms start first."""
    downstream: dict[str, list[str]] = {s: [] for s in p.upstream}
    for s, deps in p.upstream.items():
        for d in deps:
            downstream[d].append(s)
    length: dict[str, int] = {}

    def visit(s: str) -> int:
        if s not in length:
            length[s] = 1 + max((visit(t) for t in downstream[s]), default=0)
        return length[s]

    for s in p.upstream:
        visit(s)
    return length


@dataclass
class Outcome:
    """What a run of a plan did: seconds per stage run, stages that failed, stages not run
    because one upstream failed."""

    seconds: dict[str, float] = field(default_factory=dict)
    failed: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)


def run_plan(
    p: Plan,
    jobs: int,
    launch: Callable[[str, int, Path], subprocess.Popen],
    say: Callable[[str], None],
    log_dir: Path,
) -> Outcome:
    """Run the plan's stages, up to ``jobs`` at a time, each once all its upstream succeeded.

    ``launch(stage, stage_jobs, log_path)`` starts one stage writing its output to
    ``log_path``; a stage started while ``r`` stages run or wait gets ``jobs // r`` worker
    processes (at least one), so a lone stage uses every core. ``say`` receives the progress
    lines and each finished stage's output. A failed stage's downstream stages are not run;
    the others are.
    """
    priority = chain_lengths(p)
    waiting = sorted(p.upstream, key=lambda s: (-priority[s], p.stages.index(s)))
    done: set[str] = set()
    running: dict[str, tuple[subprocess.Popen, float, Path]] = {}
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
            s = ready.pop(0)
            waiting.remove(s)
            share = max(1, jobs // min(jobs, len(running) + 1 + len(ready)))
            log = log_dir / f"{s.replace('@', '_')}.log"
            running[s] = (launch(s, share, log), time.perf_counter(), log)
            say(f"[{_count(outcome, total)}/{total}] {s}: started ({share} job{'s' * (share > 1)})")
        if not running:  # every stage left was downstream of a failure
            continue
        finished = _wait_any(running)
        process, start, log = running.pop(finished)
        seconds = time.perf_counter() - start
        say(_readable(log.read_text(errors="replace")).rstrip())
        log.unlink()
        if process.returncode == 0:
            done.add(finished)
            outcome.seconds[finished] = seconds
            verdict = f"done in {seconds:.1f} s"
        else:
            outcome.failed.append(finished)
            verdict = f"FAILED (exit {process.returncode}) after {seconds:.1f} s"
        say(f"[{_count(outcome, total)}/{total}] {finished}: {verdict}")
    return outcome


def _count(outcome: Outcome, total: int) -> str:
    n = len(outcome.seconds) + len(outcome.failed) + len(outcome.skipped)
    return f"{n:{len(str(total))}d}"


def _wait_any(running: dict[str, tuple[subprocess.Popen, float, Path]]) -> str:
    """The first of the running stages to end (polled every 20 ms)."""
    while True:
        for s, (process, _, _) in running.items():
            if process.poll() is not None:
                return s
        time.sleep(0.02)


def _readable(log: str) -> str:
    """A captured stage's output as lines: of a progress bar redrawn with ``\\r``, the last
    state only."""
    return "\n".join(line.rsplit("\r", 1)[-1] for line in log.splitlines() if line.strip())


def dvc_stages(root: Path) -> tuple[dict[str, list[str]], list[str]]:
    """The DVC project's stages in ``dvc.yaml`` order → their upstream stages, and the stages
    ``dvc status`` reports as changed."""
    from dvc.repo import Repo

    with Repo(str(root)) as repo:
        graph = repo.index.graph  # edges: stage → the stages it depends on
        upstream = {s.addressing: [d.addressing for d in graph.successors(s)] for s in graph}
        changed = list(repo.status())
    return upstream, changed


def launch_dvc(root: Path) -> Callable[[str, int, Path], subprocess.Popen]:
    """``launch`` for :func:`run_plan`: ``dvc --wait-for-lock repro --single-item STAGE`` in
    ``root`` with ``PIPELINE_JOBS`` set to the stage's share of the cores."""

    def launch(stage: str, stage_jobs: int, log_path: Path) -> subprocess.Popen:
        with open(log_path, "wb") as log:
            return subprocess.Popen(
                [sys.executable, "-m", "dvc", "--wait-for-lock", "repro", "--single-item", stage],
                cwd=root,
                env=dvc_environment(PIPELINE_JOBS=str(stage_jobs)),
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
            )

    return launch


def repro(root: Path, targets: list[str], jobs: int, say: Callable[[str], None]) -> Outcome:
    """Bring the DVC pipeline in ``root`` (or the ``targets`` and what they depend on) up to
    date with up to ``jobs`` stages at a time."""
    upstream, changed = dvc_stages(root)
    p = plan(upstream, changed, targets)
    if not p.stages:
        say("Data and pipelines are up to date.")
        return Outcome()
    say(f"{len(p.stages)} of {len(upstream)} stages to run, up to {jobs} at a time")
    with tempfile.TemporaryDirectory(prefix="repro-logs-") as logs:
        return run_plan(p, jobs, launch_dvc(root), say, Path(logs))
