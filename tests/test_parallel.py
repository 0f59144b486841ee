"""Stage work over several processes: results in input order, errors surface, jobs checked."""

from __future__ import annotations

import errno
import os
import signal
import time

import pytest

from pipeline.parallel import ItemResult, jobs, ordered_map, run_items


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


@pytest.mark.parametrize("n_jobs", ["1", "3"])
def test_a_crash_or_an_error_costs_its_item_only(monkeypatch, capsys, n_jobs):
    """Each item runs in its own process: a segfault, a MemoryError, a full disk and a bug
    each give one ``error:`` line naming the item, in input order, and every other item
    is done — with one job as with three."""
    monkeypatch.setenv("PIPELINE_JOBS", n_jobs)
    outcomes, _ = run_items(_unlucky, range(8), desc="test", unit="item")
    assert outcomes == {"done": 4, "failed": 4}
    err = capsys.readouterr().err.splitlines()
    lines = [line for line in err if line.startswith(("error:", "note:"))]
    assert lines == [
        "note: item 0",
        "note: item 1",
        "error: 2: the worker crashed (signal 11, SIGSEGV); the file may be corrupt: open it"
        " in another program, or re-copy it",
        "error: 3: out of memory; free memory, or run fewer items at once (PIPELINE_JOBS=1)",
        "error: 4: No space left on device (/out/4.exr); free disk space and run the stage again",
        "error: 5: unexpected ZeroDivisionError: division by zero; please report it with this"
        " file (the other items went on)",
        "note: item 6",
        "note: item 7",
    ]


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

    from tests.conftest import REPO

    notes = [str(tmp_path / name) for name in ("a", "b")]
    code = (
        "from pipeline.parallel import isolated_map\n"
        "from tests.test_parallel import _note_pids_and_wait\n"
        "if __name__ == '__main__':\n"
        f"    list(isolated_map(_note_pids_and_wait, {notes!r}, 'wait', 'item'))\n"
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
