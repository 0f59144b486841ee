"""Stages on a real Dask cluster (``dask scheduler`` and ``dask worker`` processes on
loopback): the same bytes as one job, through a killed worker; one line when it cannot run."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from pipeline.hashing import sha256_tree
from tests.conftest import REPO, free_port, run_pipeline

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("builds")]

DASK = str(Path(sys.executable).with_name("dask"))

HIDE_THE_PROJECT = '''"""A worker preload hiding the project, as where it is not installed."""
import sys


class Hide:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] == "pipeline":
            raise ModuleNotFoundError(f"No module named {name!r}")


sys.meta_path.insert(0, Hide())
'''


class Cluster:
    """A scheduler and its workers, each a process of its own, as an operator starts them."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.address = f"tcp://127.0.0.1:{free_port()}"
        self.processes: list[subprocess.Popen] = []
        port = self.address.rsplit(":", 1)[1]
        self.scheduler = self._start("scheduler", "--host", "127.0.0.1", "--port", port)

    def _start(self, *args: str) -> subprocess.Popen:
        log = open(self.root / f"{args[0]}-{len(self.processes)}.log", "w")
        process = subprocess.Popen(
            [DASK, *args, "--no-dashboard"], cwd=self.root, stdout=log, stderr=log
        )
        self.processes.append(process)
        return process

    def add_worker(self, name: str, *extra: str) -> subprocess.Popen:
        args = ("worker", self.address, "--name", name, "--nworkers", "1", "--nthreads", "1")
        return self._start(*args, *extra)

    def client(self):
        import distributed

        return distributed.Client(self.address, timeout=30)

    def wait_for(self, n_workers: int) -> None:
        with self.client() as client:
            client.wait_for_workers(n_workers, timeout=60)

    def stop(self) -> None:
        for process in self.processes:
            process.kill()
            process.wait()


@pytest.fixture(scope="module")
def cluster(tmp_path_factory) -> Iterator[Cluster]:
    """A scheduler and two workers started from a folder of their own (not the project)."""
    cluster = Cluster(tmp_path_factory.mktemp("dask"))
    for name in ("w0", "w1"):
        cluster.add_worker(name)
    cluster.wait_for(2)
    yield cluster
    cluster.stop()


def test_stages_on_a_cluster_write_the_bytes_of_one_job(
    sample_builds, cluster, tmp_path, monkeypatch
):
    """decode, vectorize and precompute on two Dask workers: every file the same as the
    one-job build's (clone "b"), contact sheets and summaries included."""
    clone = sample_builds["b"][0]
    out = tmp_path / "processed"
    runs = {
        "decode/sample": ("decode", "raw/sample", "--session", "sample"),
        "vectorize/charcoal": (
            "vectorize", "processed/mask/charcoal", "--annotations", "raw/annotations/charcoal"
        ),
        "precompute/charcoal": (
            "precompute", "processed/mask/charcoal", out / "vectorize/charcoal",
            "--library", "charcoal",
        ),
    }  # fmt: skip
    monkeypatch.setenv("PIPELINE_SCHEDULER", cluster.address)
    for folder, args in runs.items():
        start = time.perf_counter()
        result = run_pipeline(*args, "--out", out / folder, cwd=clone)
        assert result.returncode == 0, result.stderr
        assert "(Dask, tcp://127.0.0.1:" in result.stderr  # it did run on the cluster
        print(f"\n{folder} on 2 Dask workers: {time.perf_counter() - start:.1f} s")
        assert sha256_tree(out / folder) == sha256_tree(clone / "processed" / folder), folder


def test_a_worker_killed_mid_stage_changes_no_byte(sample_builds, cluster, tmp_path):
    """SIGKILL of a worker while it decodes: its nanny restarts it, the scheduler runs the
    capture again, and the stage writes the one-job build's bytes (no temporaries left)."""
    clone = sample_builds["b"][0]
    out = tmp_path / "decode"
    env = {**os.environ, "PIPELINE_SCHEDULER": cluster.address, "PYTHONPATH": str(REPO)}
    stage = subprocess.Popen(
        [sys.executable, "-m", "pipeline", "decode", "raw/sample", "--session", "sample",
         "--out", str(out)],
        cwd=clone, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    with cluster.client() as client:
        pids = client.run(os.getpid)
        deadline = time.monotonic() + 120
        busy: list[str] = []
        while not busy and time.monotonic() < deadline and stage.poll() is None:
            busy = [w for w, tasks in client.processing().items() if tasks]
            time.sleep(0.05)
        assert busy, "no worker ever ran a capture"
        os.kill(pids[busy[0]], signal.SIGKILL)
        _, err = stage.communicate(timeout=300)
        assert stage.returncode == 0, err
        client.wait_for_workers(2, timeout=60)  # the nanny restarted it
    assert sha256_tree(out) == sha256_tree(clone / "processed" / "decode" / "sample")


def test_a_cluster_that_cannot_run_the_stage_is_one_line(
    sample_builds, cluster, tmp_path, monkeypatch
):
    """No scheduler at the address, or a worker without the project: exit 2, one
    ``error:`` line naming the address (and the worker), no file written."""
    clone = sample_builds["b"][0]
    args = ("precompute", "processed/mask/charcoal", "processed/vectorize/charcoal")
    args += ("--library", "charcoal", "--out")
    nowhere = f"tcp://127.0.0.1:{free_port()}"
    monkeypatch.setenv("PIPELINE_SCHEDULER", nowhere)
    result = run_pipeline(*args, tmp_path / "a", cwd=clone)
    assert result.returncode == 2
    assert result.stderr.startswith(f"error: PIPELINE_SCHEDULER={nowhere}: no Dask scheduler")
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert not any((tmp_path / "a").rglob("*"))

    preload = tmp_path / "hide_the_project.py"
    preload.write_text(HIDE_THE_PROJECT)
    bad = cluster.add_worker("without-the-project", "--preload", str(preload))
    try:
        cluster.wait_for(3)
        monkeypatch.setenv("PIPELINE_SCHEDULER", cluster.address)
        result = run_pipeline(*args, tmp_path / "b", cwd=clone)
    finally:
        bad.kill()
        bad.wait()
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    line = result.stderr.strip()
    assert line.startswith(f"error: PIPELINE_SCHEDULER={cluster.address}: worker "), line
    assert "cannot import pipeline.precompute.stage (ModuleNotFoundError" in line
    assert not any((tmp_path / "b").rglob("*"))
