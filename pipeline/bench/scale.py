"""Scale-out benchmark: 16 simulated captures decoded, masked and vectorised by local
processes (the baseline) and by a Dask cluster of one and of two workers, in one run
(docs/cluster.md)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from functools import partial
from pathlib import Path

CAPTURES = 16
MEDIA = ("dry_brush", "charcoal")
STAGES = ("decode", "mask", "vectorize")


def _simulate(seed: int, out_dir: Path) -> Path:
    from pipeline.simulate.capture import simulate_capture

    return simulate_capture(out_dir, medium=MEDIA[seed % len(MEDIA)], seed=300 + seed)


def _stage_args(stage: str, raw: Path, out: Path) -> list[str]:
    if stage == "decode":
        return ["decode", str(raw), "--out", str(out / "decode")]
    if stage == "mask":
        exrs = sorted(str(p) for p in (out / "decode").glob("*.exr"))
        return ["mask", *exrs, "--matte", "opaque", "--out", str(out / "mask")]
    return ["vectorize", str(out / "mask"), "--out", str(out / "vectorize")]


def _items(stage: str, out: Path) -> int:
    """How many items a stage had: captures for decode and mask, exemplars for vectorize."""
    if stage == "vectorize":
        return sum(1 for p in (out / "mask").iterdir() if (p / "exemplar.json").is_file())
    return CAPTURES


def _run_stages(raw: Path, out: Path, env: dict[str, str]) -> dict[str, float] | None:
    """Seconds per stage, or None (after printing why) if one failed."""
    seconds = {}
    for stage in STAGES:
        start = time.perf_counter()
        done = subprocess.run(
            [sys.executable, "-m", "pipeline", *_stage_args(stage, raw, out)],
            env=env,
            capture_output=True,
            text=True,
        )
        seconds[stage] = time.perf_counter() - start
        if done.returncode != 0:
            print(f"  {stage} failed: {done.stderr.strip().splitlines()[-1:]}")
            return None
    return seconds


class _Cluster:
    """``dask scheduler`` and N ``dask worker`` processes on loopback, as an operator
    starts them (one thread each, like a stage's local processes)."""

    def __init__(self, workers: int, folder: Path) -> None:
        import socket

        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        self.address = f"tcp://127.0.0.1:{port}"
        dask = str(Path(sys.executable).with_name("dask"))
        quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "cwd": folder}
        self.processes = [
            subprocess.Popen(
                [dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                **quiet,
            )
        ]
        worker = [dask, "worker", self.address, "--nthreads", "1", "--no-dashboard"]
        self.processes += [subprocess.Popen(worker, **quiet) for _ in range(workers)]
        import distributed

        with distributed.Client(self.address, timeout=60) as client:
            client.wait_for_workers(workers, timeout=120)

    def stop(self) -> None:
        for process in self.processes:
            process.kill()
            process.wait()


def run(repeats: int = 1) -> int:
    """Print seconds and items/s per stage and configuration, and Dask's overhead per item
    against local processes; every configuration's outputs are compared byte for byte."""
    from pipeline.hashing import sha256_tree
    from pipeline.parallel import ordered_map

    env = {k: v for k, v in os.environ.items() if k != "PIPELINE_SCHEDULER"}
    configurations = {
        "local processes, 2 jobs (baseline)": ({"PIPELINE_JOBS": "2"}, 0),
        "Dask, 1 worker": ({}, 1),
        "Dask, 2 workers": ({}, 2),
    }
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        raw = root / "raw"
        print(f"scale bench: simulating {CAPTURES} captures ({', '.join(MEDIA)})", flush=True)
        list(ordered_map(partial(_simulate, out_dir=raw), range(CAPTURES), "simulate", "capture"))
        results: dict[str, dict[str, float]] = {}
        digests = {}
        out = root / "out"  # the same folder each time: records name their inputs' paths
        print(f"  {'':38s}" + "".join(f"{s:>22s}" for s in STAGES) + f"{'total':>10s}")
        for label, (extra, workers) in configurations.items():
            cluster = _Cluster(workers, root) if workers else None
            run_env = {**env, **extra}
            if cluster is not None:
                run_env["PIPELINE_SCHEDULER"] = cluster.address
            times = []
            try:
                for _ in range(repeats):
                    shutil.rmtree(out, ignore_errors=True)
                    times.append(_run_stages(raw, out, run_env))
            finally:
                if cluster is not None:
                    cluster.stop()
            if any(t is None for t in times):
                return 2
            results[label] = {s: sorted(t[s] for t in times)[len(times) // 2] for s in STAGES}
            digests[label] = sha256_tree(out)
            items = {s: _items(s, out) for s in STAGES}
            _print_row(label, results[label], items, results[next(iter(configurations))])
    baseline, two = results[next(iter(configurations))], results["Dask, 2 workers"]
    overhead = {s: (two[s] - baseline[s]) / items[s] for s in STAGES}
    said = ", ".join(f"{s} {overhead[s] * 1000:+.0f} ms" for s in STAGES)
    print(f"  Dask (2 workers) against local processes (2 jobs), per item: {said}")
    first = next(iter(digests.values()))
    same = all(d == first for d in digests.values())
    print(f"  outputs byte-identical across the three: {'yes' if same else 'NO'}")
    return 0 if same else 1


def _print_row(
    label: str, seconds: dict[str, float], items: dict[str, int], baseline: dict[str, float]
) -> None:
    """One configuration's line: seconds and items/s per stage, total and its ratio."""
    cells = "".join(f"{seconds[s]:7.1f} s {items[s] / seconds[s]:6.2f}/s  " for s in STAGES)
    total = sum(seconds.values())
    ratio = total / sum(baseline.values())
    print(f"  {label:38s}{cells}{total:7.1f} s ({ratio:.2f}x)", flush=True)
