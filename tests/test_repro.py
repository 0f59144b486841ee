"""The concurrent ``repro``: which stages it runs, in what order, how many at a time, and
what a failing stage costs (:mod:`pipeline.repro`). End to end, the sample build of
``tests/conftest.py::sample_builds`` "a" runs through it and is compared byte for byte with
the serial ``dvc repro`` of "b"."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from pipeline import cores
from pipeline.checkout import dvc_environment
from pipeline.repro import (
    SECONDS_FILE,
    chain_lengths,
    plan,
    remember_seconds,
    remembered_seconds,
    run_plan,
)
from tests.conftest import dvc

GRAPH = {
    "sample": [],
    "decode": ["sample"],
    "mask@a": ["decode"],
    "mask@b": ["decode"],
    "release@a": ["mask@a"],
    "release@b": ["mask@b"],
    "pen": [],
}


def _launcher(events: Path, fail: set[str] = frozenset()):
    """Each stage a real process that records its start and end and sleeps 0.3 s."""

    def launch(stage: str, jobs: int, log: Path) -> subprocess.Popen:
        code = (
            "import json, sys, time\n"
            f"f = open({str(events)!r}, 'a'); stage = {stage!r}\n"
            "f.write(json.dumps([stage, 'start', time.time()]) + '\\n'); f.flush()\n"
            f"print('working on', stage, {jobs}); time.sleep(0.3)\n"
            "f.write(json.dumps([stage, 'end', time.time()]) + '\\n'); f.close()\n"
            f"sys.exit({1 if stage in fail else 0})\n"
        )
        with open(log, "w") as out:
            return subprocess.Popen([sys.executable, "-c", code], stdout=out)

    return launch


def _spans(events: Path) -> dict[str, tuple[float, float]]:
    rows = [json.loads(line) for line in events.read_text().splitlines()]
    start = {s: t for s, kind, t in rows if kind == "start"}
    return {s: (start[s], t) for s, kind, t in rows if kind == "end"}


def test_plan_runs_what_changed_and_everything_downstream():
    p = plan(GRAPH, changed=["mask@a", "pen"])
    assert p.stages == ["mask@a", "release@a", "pen"]
    assert p.upstream["release@a"] == {"mask@a"} and p.upstream["mask@a"] == set()
    assert plan(GRAPH, changed=["sample"], targets=["release@b"]).stages == [
        "sample",
        "decode",
        "mask@b",
        "release@b",
    ]
    assert plan(GRAPH, changed=[]).stages == []
    assert chain_lengths(plan(GRAPH, changed=["sample", "pen"]))["sample"] == 4


def test_independent_stages_overlap_dependent_ones_wait(tmp_path):
    events, lines = tmp_path / "events.jsonl", []
    outcome = run_plan(
        plan(GRAPH, changed=["sample", "pen"]), 2, _launcher(events), lines.append, tmp_path
    )
    spans = _spans(events)
    assert set(spans) == set(GRAPH) and set(outcome.seconds) == set(GRAPH)
    for stage, deps in GRAPH.items():
        for d in deps:  # a stage starts only after every stage it depends on has ended
            assert spans[stage][0] >= spans[d][1], (stage, d)
    times = sorted({t for span in spans.values() for t in span})
    busy = [sum(a <= t < b for a, b in spans.values()) for t in times]
    assert max(busy) == 2, busy  # two at a time, never more
    assert any("working on mask@a" in line for line in lines)  # each stage's output relayed
    # The long arm first: 'sample' (4 stages to the end) is started before 'pen' (1).
    started = [line.split()[1].rstrip(":") for line in lines if line.endswith("started")]
    assert started.index("sample") < started.index("pen"), started


def test_the_stages_that_took_longest_last_time_start_first(tmp_path):
    """With the seconds each stage took the last time, the longest chain is the one that
    takes longest, not the one with most stages; a file that is not such a record is
    ignored."""
    events, lines = tmp_path / "events.jsonl", []
    timed = {"sample": 1.0, "decode": 1.0, "mask@a": 1.0, "release@a": 1.0, "pen": 60.0}
    run_plan(
        plan(GRAPH, changed=["sample", "pen"]),
        1,
        _launcher(events),
        lines.append,
        tmp_path,
        seconds=timed,
    )
    started = [line.split()[1].rstrip(":") for line in lines if line.endswith("started")]
    assert started[0] == "pen", started
    (tmp_path / ".dvc" / "tmp").mkdir(parents=True)
    remember_seconds(tmp_path, {"pen": 12.345})
    assert remembered_seconds(tmp_path) == {"pen": 12.35}
    (tmp_path / SECONDS_FILE).write_text('["not", "a record"]')
    assert remembered_seconds(tmp_path) == {}


def test_a_stage_waits_for_the_core_a_stages_worker_holds(tmp_path):
    """With a pool, a ready stage starts once a core is free: while a worker of another
    stage holds the second core the stages run one at a time and the pool says a stage
    waits (so the stages' workers take no more); once it is given back, two at a time."""
    events, lines, marks = tmp_path / "events.jsonl", [], []
    pool = cores.make_pool(tmp_path / "cores", 2)
    held = cores.take(pool)  # a worker of some stage, on the second core

    def finish(stage: str) -> None:
        marks.append((pool / cores.WAITING).exists())
        held.give_back()

    graph = {"a": [], "b": [], "c": [], "d": [], "e": []}
    run_plan(plan(graph, list(graph)), 2, _launcher(events), lines.append, tmp_path, finish, pool)
    spans = sorted(_spans(events).values())
    assert len(spans) == len(graph) and marks[0], marks
    assert spans[0][1] <= spans[1][0]  # the first ran alone
    times = sorted({t for span in spans for t in span})
    busy = [sum(a <= t < b for a, b in spans) for t in times]
    assert max(busy) == 2, busy  # then two at a time
    assert not (pool / cores.WAITING).exists()  # cleared once nothing waits
    assert cores.take(pool, ready_first=False) is not None  # the stages' cores given back


def test_a_stage_that_ends_hands_its_core_to_the_next_ready_one(tmp_path):
    """While a stage that ended is recorded (DVC hashing and caching its outputs), its core
    stays with ``repro`` for the stage it made ready; a running stage's worker asking for
    cores all the while (holding each 2 s, as an item) does not get it first."""
    events, lines = tmp_path / "events.jsonl", []
    pool = cores.make_pool(tmp_path / "cores", 2)
    stop = threading.Event()

    def worker() -> None:  # items of 2 s, one more on every core it gets
        held: list[tuple[cores.Slot, float]] = []
        while not stop.is_set():
            slot = cores.take(pool)
            if slot is not None:
                held.append((slot, time.perf_counter() + 2.0))
            for item in [h for h in held if h[1] <= time.perf_counter()]:
                item[0].give_back()
                held.remove(item)
            time.sleep(0.002)
        for slot, _ in held:
            slot.give_back()

    thread = threading.Thread(target=worker)
    thread.start()
    try:
        run_plan(
            plan({"a": [], "b": ["a"]}, ["a", "b"]),
            2,
            _launcher(events),
            lines.append,
            tmp_path,
            lambda stage: time.sleep(0.3),
            pool,
        )
    finally:
        stop.set()
        thread.join()
    spans = _spans(events)
    delay = spans["b"][0] - spans["a"][1]  # the 0.3 s of recording a, and b's start
    assert delay < 0.3 + 0.7, delay  # a worker's item would hold it 2 s


def test_a_failed_stage_costs_only_what_is_downstream(tmp_path):
    events, lines = tmp_path / "events.jsonl", []
    outcome = run_plan(
        plan(GRAPH, changed=["sample", "pen"]),
        2,
        _launcher(events, fail={"mask@a"}),
        lines.append,
        tmp_path,
    )
    assert outcome.failed == ["mask@a"] and outcome.skipped == ["release@a"]
    assert set(outcome.seconds) == set(GRAPH) - {"mask@a", "release@a"}
    assert "release@a" not in _spans(events)
    assert any("mask@a: FAILED" in line for line in lines)
    assert not list(tmp_path.glob("*.log"))  # the captured outputs are relayed, then gone
    # The last stage running fails with stages still waiting on it: they are not run, and
    # the run ends.
    outcome = run_plan(
        plan(GRAPH, changed=["sample"]),
        2,
        _launcher(events, fail={"decode"}),
        lines.append,
        tmp_path,
    )
    assert outcome.failed == ["decode"] and sorted(outcome.skipped) == sorted(
        ["mask@a", "mask@b", "release@a", "release@b"]
    )


def test_outside_a_dvc_project_or_with_a_broken_dvc_yaml_it_is_one_error_line(tmp_path):
    env = {"PYTHONPATH": str(Path(__file__).resolve().parents[1]), "PATH": "/usr/bin:/bin"}

    def repro(*targets: str) -> subprocess.CompletedProcess:
        command = [sys.executable, "-m", "pipeline", "repro", *targets]
        return subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, env=env)

    runs = [repro()]
    subprocess.run(["git", "init", "-q"], cwd=tmp_path, check=True)
    subprocess.run([sys.executable, "-m", "dvc", "init", "-q"], cwd=tmp_path, check=True, env=env)
    (tmp_path / "dvc.yaml").write_text("stages:\n  a:\n    cmd: echo ${nothere}\n")
    runs.append(repro())
    (tmp_path / "dvc.yaml").write_text("stages:\n  a:\n    cmd: echo a\n")
    runs.append(repro("b"))
    for run, said in zip(runs, ("no DVC pipeline", "nothere", "no stage named b"), strict=True):
        assert run.returncode == 2 and run.stderr.count("\n") == 1, run.stderr
        assert run.stderr.startswith("error: ") and said in run.stderr, run.stderr


PROJECT = """\
stages:
  code:
    cmd: python -m pipeline code --out out/code decode mask
    deps: [in.txt]
    outs: [out/code]
  copy:
    cmd: cp out/code/*.json . && echo "$DVC_STAGE" > stage.txt
    deps: [out/code]
    outs: [decode.json, mask.json, stage.txt]
  broken:
    cmd: python -m pipeline code --out out/bad nosuch
    deps: [in.txt]
    outs: [out/bad]
  after_broken:
    cmd: echo never > never.txt
    deps: [out/bad]
    outs: [never.txt]
"""


def _project(folder: Path) -> Path:
    folder.mkdir()
    subprocess.run(["git", "init", "-q"], cwd=folder, check=True)
    subprocess.run([sys.executable, "-m", "dvc", "init", "-q"], cwd=folder, check=True)
    (folder / "dvc.yaml").write_text(PROJECT)
    (folder / "in.txt").write_text("one\n")
    return folder


def _repro(project: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "pipeline", "repro"],
        cwd=project,
        capture_output=True,
        text=True,
        env=dvc_environment(),
    )


@pytest.mark.slow
def test_a_project_built_by_repro_is_the_one_dvc_repro_builds(tmp_path):
    """The commands run outside DVC (a pipeline command in a preforked child, a shell
    command in DVC's shell), DVC's steps around them in one process: the same outputs and
    the same dvc.lock as ``dvc repro``, and DVC finds nothing left to do."""
    ours, theirs = _project(tmp_path / "ours"), _project(tmp_path / "theirs")
    run = _repro(ours)
    # The failing stage: its own error line relayed, the command's one error line, exit 2;
    # what is downstream of it not run, the others finished and recorded.
    assert run.returncode == 2, run.stdout + run.stderr
    assert "error: dvc.yaml: no command nosuch" in run.stdout
    assert run.stderr.count("\n") == 1 and "broken failed" in run.stderr, run.stderr
    assert "after_broken: not run" in run.stdout and not (ours / "never.txt").exists()
    assert set(remembered_seconds(ours)) == {"code", "copy"}  # the next run's order
    assert (ours / "stage.txt").read_text() == "copy\n"  # DVC's environment for the stage
    dvc("repro", "copy", cwd=theirs)
    for name in ("decode.json", "mask.json", "stage.txt", "out/code/decode.json"):
        assert (ours / name).read_bytes() == (theirs / name).read_bytes(), name
    assert (ours / "dvc.lock").read_text() == (theirs / "dvc.lock").read_text()
    assert "broken" in dvc("status", cwd=ours) and "copy" not in dvc("status", cwd=ours)
    # Fixed, a second run runs the broken arm only; then nothing is left to do.
    (ours / "dvc.yaml").write_text(PROJECT.replace("nosuch", "decode"))
    again = _repro(ours)
    assert again.returncode == 0, again.stdout + again.stderr
    assert "2 of 4 stages to run" in again.stdout and (ours / "never.txt").is_file()
    assert "up to date" in dvc("status", cwd=ours)
    # A dependency edited back and forth: DVC's run cache gives the outputs back.
    (ours / "in.txt").write_text("two\n")
    assert _repro(ours).returncode == 0
    (ours / "in.txt").write_text("one\n")
    last = _repro(ours)
    assert last.returncode == 0 and "up to date" in dvc("status", cwd=ours), last.stdout
    assert "code: outputs restored from DVC's run cache" in last.stdout, last.stdout
    assert "copy: unchanged" in last.stdout and "broken: outputs restored" in last.stdout


def test_interrupted_the_stages_that_finished_are_in_dvc_lock(tmp_path):
    """``dvc.lock`` is written for several stages at once (and at the end): a run stopped
    by Ctrl-C still records every stage that finished, so the next run does not redo it."""
    project = _project(tmp_path / "p")
    (project / "dvc.yaml").write_text(
        "stages:\n"
        "  quick:\n    cmd: echo quick > quick.txt\n    deps: [in.txt]\n    outs: [quick.txt]\n"
        "  slow:\n    cmd: sleep 600 && echo slow > slow.txt\n    deps: [in.txt]\n"
        "    outs: [slow.txt]\n"
    )
    run = subprocess.Popen(
        [sys.executable, "-m", "pipeline", "repro", "--jobs", "2"],
        cwd=project,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=dvc_environment(),
        # Ctrl-C as a terminal delivers it, even when this suite runs in the background
        # (where the shell starts it with SIGINT ignored, and children inherit that).
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    said = []
    for line in run.stdout:
        said.append(line)
        if "quick: done" in line:
            break
    assert said and "quick: done" in said[-1], "".join(said)  # slow cannot end first
    time.sleep(0.3)
    run.send_signal(signal.SIGINT)
    _, err = run.communicate(timeout=60)
    assert run.returncode == 130 and err.startswith("error: interrupted"), err
    lock = (project / "dvc.lock").read_text()
    assert "quick:" in lock and "slow:" not in lock, lock
    assert "quick" not in dvc("status", cwd=project) and "slow" in dvc("status", cwd=project)
