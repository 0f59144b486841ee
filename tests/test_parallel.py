"""Stage work over several processes: results in input order, errors surface, jobs checked."""

from __future__ import annotations

import errno
import os
import signal
import time

import pytest

from pipeline.errors import InputError
from pipeline.parallel import ItemResult, isolated_map, jobs, ordered_map, run_items
from tests.conftest import REPO


def _slow_square(x: int) -> tuple[int, int]:
    """x², after a pause that makes early items finish last; and the process that ran it."""
    time.sleep(0.05 * (6 - x))
    return x * x, os.getpid()


def _fail_on_three(x: int) -> int:
    if x == 3:
        raise ValueError(f"item {x} is bad")
    return x


def test_results_keep_input_order_across_processes(monkeypatch):
    monkeypatch.setenv("PIPELINE_JOBS", "3")
    results = list(ordered_map(_slow_square, range(6), desc="test", unit="item"))
    assert [r for r, _ in results] == [x * x for x in range(6)]
    pids = {pid for _, pid in results}
    assert os.getpid() in pids  # this process takes the items no worker has started
    assert len(pids) >= 2, "nothing ran in a worker process"


def _environment(_: int) -> tuple[int, str | None, str | None]:
    time.sleep(0.2)
    return os.getpid(), os.environ.get("PIPELINE_JOBS"), os.environ.get("OMP_NUM_THREADS")


def test_workers_run_one_job_and_this_processs_blas_threads(monkeypatch):
    """An item that maps again runs its part in its own worker; this process is unchanged,
    and workers keep its BLAS thread count (the bits of a solve depend on it)."""
    monkeypatch.setenv("PIPELINE_JOBS", "2")
    seen = list(ordered_map(_environment, range(4), desc="test", unit="item"))
    workers = {(jobs_, threads) for pid, jobs_, threads in seen if pid != os.getpid()}
    assert workers == {("1", os.environ.get("OMP_NUM_THREADS"))}
    assert os.environ["PIPELINE_JOBS"] == "2"


def test_one_job_runs_everything_here(monkeypatch):
    monkeypatch.setenv("PIPELINE_JOBS", "1")
    results = list(ordered_map(_slow_square, range(3), desc="test", unit="item"))
    assert {pid for _, pid in results} == {os.getpid()}


def test_a_workers_error_is_raised_in_order(monkeypatch):
    monkeypatch.setenv("PIPELINE_JOBS", "2")
    seen = []
    with pytest.raises(ValueError, match="item 3 is bad"):
        for value in ordered_map(_fail_on_three, range(8), desc="test", unit="item"):
            seen.append(value)
    assert seen == [0, 1, 2]


def _where(x: int) -> tuple[int, int, str | None, str | None]:
    """x², after a pause that makes early items finish last; where and how it ran."""
    time.sleep(0.05 * (6 - x))
    env = os.environ
    return x * x, os.getpid(), env.get("PIPELINE_JOBS"), env.get("PIPELINE_SCHEDULER")


def test_on_a_dask_cluster_results_and_errors_keep_input_order(monkeypatch):
    """``PIPELINE_SCHEDULER=local:2``: items run in two Dask worker processes, one job each
    and no cluster of their own; results come back in input order, an error in its turn."""
    monkeypatch.setenv("PIPELINE_SCHEDULER", "local:2")
    monkeypatch.chdir(REPO)
    results = list(ordered_map(_where, range(6), desc="test", unit="item"))
    assert [r[0] for r in results] == [x * x for x in range(6)]
    assert len({r[1] for r in results}) == 2 and os.getpid() not in {r[1] for r in results}
    assert {r[2:] for r in results} == {("1", None)}
    seen = []
    with pytest.raises(ValueError, match="item 3 is bad"):
        for value in ordered_map(_fail_on_three, range(8), desc="test", unit="item"):
            seen.append(value)
    assert seen == [0, 1, 2]


@pytest.mark.parametrize("value", ["tcp://nohost", "127.0.0.1:8786", "local:0"])
def test_bad_schedulers_are_refused_by_name(monkeypatch, value):
    monkeypatch.setenv("PIPELINE_SCHEDULER", value)
    with pytest.raises(InputError, match=f"PIPELINE_SCHEDULER='{value}'.*tcp://HOST:PORT"):
        list(ordered_map(_fail_on_three, range(2), desc="test", unit="item"))


@pytest.mark.parametrize("value", ["0", "-2", "two"])
def test_bad_job_counts_are_refused_by_name(monkeypatch, value):
    monkeypatch.setenv("PIPELINE_JOBS", value)
    with pytest.raises(ValueError, match=f"PIPELINE_JOBS='{value}'.*whole number >= 1"):
        jobs()


def test_default_is_the_usable_cores(monkeypatch):
    monkeypatch.delenv("PIPELINE_JOBS", raising=False)
    assert jobs() == len(os.sched_getaffinity(0))


def _unlucky(x: int) -> ItemResult:
    """Item 2 crashes its process as a decoder's segfault would; 3 runs out of memory;
    4 finds the disk full; 5 meets a bug; the others are fine."""
    if x == 2:
        os.kill(os.getpid(), signal.SIGSEGV)
    if x == 3:
        raise MemoryError
    if x == 4:
        raise OSError(errno.ENOSPC, "No space left on device", f"/out/{x}.exr")
    if x == 5:
        raise ZeroDivisionError("division by zero")
    return ItemResult("done", [f"note: item {x}"])


CRASHED = {
    "local": "error: 2: the worker crashed (signal 11, SIGSEGV); the file may be corrupt: open"
    " it in another program, or re-copy it",
    "dask": "error: 2: every worker running it died; the file may be corrupt, or the workers"
    " short of memory: see the workers' logs",
}


@pytest.mark.parametrize("n_jobs", ["1", "3", "local:2"])
def test_a_crash_or_an_error_costs_its_item_only(monkeypatch, capsys, tmp_path, n_jobs):
    """A segfault ends its worker only, and it, a MemoryError, a full disk and a bug
    each give one ``error:`` line naming the item, in input order, and every other item
    is done — with one job as with three, and on a Dask cluster of two worker processes
    (where the segfaulting item is retried on restarted workers, then given up)."""
    dask = n_jobs.startswith("local:")
    monkeypatch.setenv("PIPELINE_SCHEDULER" if dask else "PIPELINE_JOBS", n_jobs)
    monkeypatch.chdir(REPO)  # Dask workers import this module from here
    (tmp_path / ".left.tmp123").write_text("a dead item's temporary")
    outcomes, _ = run_items(_unlucky, range(8), desc="test", unit="item", out_dir=tmp_path)
    assert outcomes == {"done": 4, "failed": 4}
    assert not list(tmp_path.iterdir())  # swept once every item had finished
    err = capsys.readouterr().err.splitlines()
    lines = [line for line in err if line.startswith(("error:", "note:"))]
    assert lines == [
        "note: item 0",
        "note: item 1",
        CRASHED["dask" if dask else "local"],
        "error: 3: out of memory; free memory, or run fewer items at once (PIPELINE_JOBS=1)",
        "error: 4: No space left on device (/out/4.exr); free disk space and run the stage again",
        "error: 5: unexpected ZeroDivisionError: division by zero; please report it with this"
        " file (the other items went on)",
        "note: item 6",
        "note: item 7",
    ]


def _pid_or_crash(x: int) -> ItemResult:
    """The worker's pid as the item's note; item 3 segfaults its worker."""
    if x == 3:
        os.kill(os.getpid(), signal.SIGSEGV)
    time.sleep(0.02)
    return ItemResult("done", [str(os.getpid())])


def test_workers_take_item_after_item_and_a_crash_replaces_one(monkeypatch, tmp_path):
    """Two jobs, ten items: two worker processes run them all (what an item loads is loaded
    once per worker); the segfault of item 3 ends its worker, a third takes over."""
    monkeypatch.setenv("PIPELINE_JOBS", "2")
    results = list(isolated_map(_pid_or_crash, range(10), "pids", "item", tmp_path))
    pids = [int(r.messages[0]) for i, r in enumerate(results) if i != 3]
    assert results[3].outcome == "failed" and "SIGSEGV" in results[3].messages[0]
    assert len(set(pids)) == 3, pids
    assert os.getpid() not in pids
    before, after = set(pids[:3]), set(pids[3:])
    assert len(before) <= 2 and len(after) <= 2 and after - before  # a new worker after it


def _note_pids_and_wait(path: str) -> ItemResult:
    """Write this worker's pid and its parent's (the fork server), then work for a minute."""
    with open(f"{path}.tmp", "w") as handle:
        handle.write(f"{os.getpid()} {os.getppid()}")
    os.replace(f"{path}.tmp", path)
    time.sleep(60)
    return ItemResult("done")


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as handle:
            return handle.read().rsplit(")", 1)[1].split()[0] != "Z"  # a zombie has died
    except FileNotFoundError:
        return False


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="reads /proc")
def test_killing_the_stage_leaves_no_worker_behind(tmp_path):
    """SIGKILL of a stage's process mid-item: its workers and the fork server exit too."""
    import subprocess
    import sys

    notes = [str(tmp_path / name) for name in ("a", "b")]
    out = str(tmp_path)
    code = (
        "from pipeline.parallel import isolated_map\n"
        "from tests.test_parallel import _note_pids_and_wait\n"
        "if __name__ == '__main__':\n"
        f"    list(isolated_map(_note_pids_and_wait, {notes!r}, 'wait', 'item', {out!r}))\n"
    )
    stage = subprocess.Popen(
        [sys.executable, "-c", code], cwd=REPO, env={**os.environ, "PIPELINE_JOBS": "2"},
        stderr=subprocess.DEVNULL,
    )  # fmt: skip
    deadline = time.monotonic() + 60
    while not all(os.path.exists(n) for n in notes) and time.monotonic() < deadline:
        time.sleep(0.1)
    pids = {int(p) for n in notes for p in open(n).read().split()}
    assert len(pids) == 3 and all(_alive(p) for p in pids)  # two workers, one fork server
    stage.send_signal(signal.SIGKILL)
    stage.wait()
    deadline = time.monotonic() + 10
    while any(_alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [p for p in pids if _alive(p)], "processes outlived the killed stage"


def _slow_item(x: int) -> ItemResult:
    time.sleep(1.5)
    return ItemResult("done", [f"note: item {x}"])


def test_a_scheduler_that_goes_away_stops_the_map_with_one_error(tmp_path, monkeypatch):
    """A real ``dask scheduler`` and ``dask worker`` (processes of their own); the scheduler
    is SIGKILLed while items run: the map stops with one InputError naming the address."""
    import subprocess
    import sys
    import threading
    from pathlib import Path

    from tests.conftest import free_port

    dask = str(Path(sys.executable).with_name("dask"))
    address = f"tcp://127.0.0.1:{free_port()}"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    quiet = {"cwd": REPO, "env": env, "stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    port = address.rsplit(":", 1)[1]
    scheduler = subprocess.Popen(
        [dask, "scheduler", "--host", "127.0.0.1", "--port", port, "--no-dashboard"], **quiet
    )
    worker = subprocess.Popen(
        [dask, "worker", address, "--nthreads", "1", "--no-dashboard"], **quiet
    )
    try:
        import distributed

        with distributed.Client(address, timeout=60) as client:
            client.wait_for_workers(1, timeout=60)
        monkeypatch.setenv("PIPELINE_SCHEDULER", address)
        monkeypatch.chdir(REPO)
        threading.Timer(4.0, scheduler.kill).start()
        done = []
        with pytest.raises(InputError, match="the scheduler went away") as caught:
            for result in isolated_map(_slow_item, range(12), "test", "item", tmp_path):
                done.append(result)
        assert str(caught.value).startswith(f"PIPELINE_SCHEDULER={address}: ")
        assert "\n" not in str(caught.value) and 0 < len(done) < 12
    finally:
        for process in (scheduler, worker):
            process.kill()
            process.wait()


def _span(x: int) -> tuple[int, float, float]:
    """The process, start and end of an item that takes 0.2 s."""
    start = time.time()
    time.sleep(0.2)
    return os.getpid(), start, time.time()


def _span_item(x: int) -> ItemResult:
    pid, start, end = _span(x)
    return ItemResult("done", [f"{pid} {start} {end}"])


def _most_at_once(spans: list[tuple[float, float]]) -> int:
    return max(sum(a <= t < b for a, b in spans) for t in sorted({a for a, _ in spans}))


def test_a_shared_pool_of_cores_gates_every_worker_beyond_the_first(monkeypatch, tmp_path):
    """In ``pipeline repro``'s pool (docs/reproducibility.md) a stage's own core is held for
    it; while another stage holds the other core, its items run one at a time (in this
    process for ``ordered_map``); once that core is free, two at a time."""
    from pipeline import cores

    pool = cores.make_pool(tmp_path / "cores", 2)
    monkeypatch.setenv("PIPELINE_CORES", str(pool))
    monkeypatch.setenv("PIPELINE_JOBS", "2")
    own, other = cores.take(pool), cores.take(pool)
    gated = list(ordered_map(_span, range(4), desc="test", unit="item"))
    assert {pid for pid, *_ in gated} == {os.getpid()}
    results = list(isolated_map(_span_item, range(4), "test", "item", tmp_path))
    spans = [tuple(map(float, r.messages[0].split()[1:])) for r in results]
    assert _most_at_once(spans) == 1, spans
    other.give_back()
    free = list(ordered_map(_span, range(4), desc="test", unit="item"))
    assert len({pid for pid, *_ in free}) == 2
    results = list(isolated_map(_span_item, range(4), "test", "item", tmp_path))
    spans = [tuple(map(float, r.messages[0].split()[1:])) for r in results]
    assert _most_at_once(spans) == 2, spans
    own.give_back()
    assert cores.take(pool) is not None and cores.take(pool) is not None  # all given back


WHERE_WORKERS_COME_FROM = """
import os, sys, threading, time
import tests.test_parallel as here
from pipeline.parallel import ordered_map
if __name__ == "__main__":
    here.MARK["value"] = "set in the stage"
    if sys.argv[1] == "threaded":
        threading.Thread(target=time.sleep, args=(30,), daemon=True).start()
    seen = ordered_map(here._marked, range(6), desc="test", unit="item")
    print(sorted({str((pid != os.getpid(), mark)) for pid, mark in seen}))
"""

MARK: dict[str, str | None] = {"value": None}


def _marked(_: int) -> tuple[int, str | None]:
    """The process, and the mark it sees."""
    time.sleep(0.1)
    return os.getpid(), MARK["value"]


def test_workers_are_forks_of_a_one_thread_stage_else_from_the_fork_server():
    """A stage running one thread forks its workers (they see what it has set up); with
    a second thread running, they come from the fork server (a clean import)."""
    import subprocess
    import sys

    seen = {}
    for mode in ("one", "threaded"):
        run = subprocess.run(
            [sys.executable, "-c", WHERE_WORKERS_COME_FROM, mode],
            cwd=REPO,
            capture_output=True,
            text=True,
            # One BLAS thread, as python -m pipeline fixes it (OpenBLAS starts its own).
            env={**os.environ, "PIPELINE_JOBS": "2", "OPENBLAS_NUM_THREADS": "1"},
            timeout=120,
        )
        assert run.returncode == 0, run.stderr
        seen[mode] = run.stdout.strip()
    # (ran in a worker, the mark it saw): the stage's own items, then its workers'
    assert seen["one"] == str(["(False, 'set in the stage')", "(True, 'set in the stage')"])
    assert seen["threaded"] == str(["(False, 'set in the stage')", "(True, None)"])
