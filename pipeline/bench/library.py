"""Library benchmark: load, size, precompute speed and the whole sample build from RAW."""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from pipeline.bench.timing import bench_exemplar, median_seconds
from pipeline.params import load_params


def _folder_bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


def run(repeats: int = 5) -> int:
    """Library load, size, precompute speed and the whole sample build from RAW."""
    import numpy as np

    from pipeline.library import load
    from pipeline.precompute.fields import oriented_neighbourhoods
    from pipeline.precompute.stage import precompute_exemplar
    from pipeline.vectorize.stage import vectorize_exemplar

    releases = sorted(Path("processed/libraries").glob("*/*/library.json"))
    if not releases:
        print("no released libraries in processed/libraries: run ./run demo first")
        return 2
    largest = max((p.parent for p in releases), key=_folder_bytes)
    n = len(load(largest).exemplars)

    def eager() -> None:
        # Baseline: read every array of every exemplar up front.
        for f in sorted((largest / "exemplars").glob("*.npz")):
            with np.load(f) as npz:
                [npz[k] for k in npz.files]

    def lazy() -> None:
        assert load(largest).exemplars[0].features.shape[1] == 32

    eager(), lazy()
    t_lazy, t_eager = median_seconds(lazy, repeats), median_seconds(eager, repeats)
    print(f"library bench: largest sample library {largest} ({n} exemplars), median of {repeats}")
    print(f"  load (verify every checksum, arrays lazily): {t_lazy:.3f} s (goal <= 0.5)")
    print(f"  baseline, read every array eagerly:           {t_eager:.3f} s")
    print(f"  size on disk: {_folder_bytes(largest) / n / 1e6:.2f} MB per exemplar")

    params = load_params("vectorize")
    lightness_L, alpha, mask, _ = bench_exemplar()
    v = vectorize_exemplar(lightness_L, alpha, mask, None, params)
    vector = {
        "spine": v.samples.tolist(),
        "u": np.linspace(0, 1, len(v.samples)).tolist(),
        "samples": [
            {"l": a.tolist(), "r": b.tolist()} for a, b in zip(v.left, v.right, strict=True)
        ],
    }
    uv = np.dstack([np.nan_to_num(v.uv), np.isfinite(v.uv[..., :1])]).astype(np.float32)
    l16 = np.round(lightness_L / 100 * 65535).astype(np.uint16)
    a16 = np.round(alpha * 65535).astype(np.uint16)
    t_pre = median_seconds(lambda: precompute_exemplar(l16, a16, mask, uv, vector, True), repeats)
    image = lightness_L.astype(np.float32) / 100
    orientation = np.dstack([np.ones_like(image), np.zeros_like(image)])
    ys, xs = np.nonzero(mask)
    pixels = np.stack([xs, ys], axis=1)[:2000]

    def per_pixel() -> None:
        from scipy import ndimage

        for x, y in pixels:
            up, side = orientation[y, x], np.array([-orientation[y, x, 1], orientation[y, x, 0]])
            for a in range(-2, 3):
                for b in range(-2, 3):
                    p = np.array([x, y]) + a * up + b * side
                    ndimage.map_coordinates(image, [[p[1]], [p[0]]], order=1)

    t_loop = median_seconds(per_pixel, 1) / len(pixels)
    t_vec = median_seconds(lambda: oriented_neighbourhoods(image, orientation, pixels), repeats)
    t_vec /= len(pixels)
    print(f"  precompute of a 512 x 512 exemplar (SDF on): {t_pre:.3f} s")
    print(
        f"  oriented 5x5 neighbourhoods: {t_vec * 1e6:.2f} us/px vectorised, "
        f"{t_loop * 1e6:.0f} us/px per-pixel loop ({t_loop / t_vec:.0f}x)"
    )

    _print_import_times(repeats)

    from pipeline.checkout import clone_checkout
    from pipeline.hashing import sha256_tree
    from pipeline.parallel import jobs

    with tempfile.TemporaryDirectory() as tmp:
        builds = {}
        for label, command, n_jobs in (
            ("concurrent", ["-m", "pipeline", "repro", "--jobs", str(jobs())], jobs()),
            ("serial", ["-m", "dvc", "repro"], 1),
        ):
            clone = clone_checkout(Path.cwd(), Path(tmp) / label)
            env = {"PIPELINE_JOBS": str(n_jobs)}
            builds[label] = (clone, *_timed_repro(clone, command, env, label))
            if builds[label][1] is None:
                return 2
        (clone, total, stages), (serial_clone, serial_total, serial_stages) = builds.values()
        count = len(list((clone / "processed" / "libraries").glob("*/*/exemplars/*.npz")))
        identical = all(
            sha256_tree(clone / d) == sha256_tree(serial_clone / d)
            for d in ("raw/sample", "raw/sample_pen", "processed")
        )
    print(
        f"  whole sample build, RAW simulation to released libraries: {total:.0f} s for "
        f"{count} exemplars, {len(stages)} stages, by python -m pipeline repro --jobs {jobs()} "
        f"(goal <= 60 s); baseline dvc repro, one stage and one job at a time, "
        f"{serial_total:.0f} s ({serial_total / total:.2f}x); outputs byte-identical: "
        f"{'yes' if identical else 'NO'}"
    )
    print("  slowest stages (concurrent / serial), s:")
    for stage in sorted(stages, key=stages.get, reverse=True)[:8]:
        print(f"    {stage:32s} {stages[stage]:6.1f}  {serial_stages.get(stage, 0):6.1f}")
    return 0 if identical else 1


STAGE_MODULES = {
    "sample": "pipeline.simulate.sample",
    "decode": "pipeline.decode.stage",
    "mask": "pipeline.masking.stage",
    "vectorize": "pipeline.vectorize.stage",
    "precompute": "pipeline.precompute.stage",
    "release": "pipeline.release.assemble",
    "charts": "pipeline.charts.stage",
    "interactions": "pipeline.interactions.stage",
    "smudges": "pipeline.interactions.smudge",
}
"""Each DVC stage's command → the module its ``main`` imports (what a stage's new Python
process pays for before it does any work)."""


def _print_import_times(repeats: int) -> None:
    """Seconds a new Python process takes for ``--help`` and to import each stage."""
    import subprocess

    def seconds(*args: str) -> float:
        run = lambda: subprocess.run([sys.executable, *args], capture_output=True, check=True)  # noqa: E731
        return median_seconds(run, max(repeats, 3))

    print(f"  python -m pipeline --help: {seconds('-m', 'pipeline', '--help'):.2f} s (goal <= 0.5)")
    bare = seconds("-c", "pass")
    times = {stage: seconds("-c", f"import {m}") - bare for stage, m in STAGE_MODULES.items()}
    said = ", ".join(f"{stage} {t:.2f}" for stage, t in times.items())
    print(f"  import time per stage, s (beyond Python's own {bare:.2f} s): {said}")


def _progress(label: str, start: float, said: str) -> None:
    print(f"    {label} build, {time.perf_counter() - start:5.0f} s: {said}", file=sys.stderr)


def _timed_repro(
    clone: Path, command: list[str], env: dict[str, str], label: str
) -> tuple[float | None, dict[str, float]]:
    """A build in ``clone`` (``python`` + ``command``): total seconds (None if it failed) and
    seconds per stage (from ``repro``'s "STAGE: done in S s" lines, or between ``dvc
    repro``'s "Running stage" lines). Each stage's start or end is a progress line on
    stderr, labelled ``label``."""
    import re
    import subprocess

    from pipeline.checkout import dvc_environment

    start = time.perf_counter()
    run = subprocess.Popen(
        [sys.executable, *command],
        cwd=clone,
        env=dvc_environment(**env),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    starts, reported, tail = [], {}, []
    for line in run.stdout:
        tail = [*tail[-40:], line]
        if line.startswith("Running stage '"):
            starts.append((line.split("'")[1], time.perf_counter()))
            _progress(label, start, f"{starts[-1][0]} started")
        done = re.match(r"\[\s*\d+/\d+\] (\S+): done in ([\d.]+) s", line)
        if done:
            reported[done[1]] = float(done[2])
            _progress(label, start, f"{done[1]} done")
    run.wait()
    end = time.perf_counter()
    if run.returncode != 0:
        print("".join(tail))
        return None, {}
    if reported:
        return end - start, reported
    ends = [t for _, t in starts[1:]] + [end]
    return end - start, {name: e - t for (name, t), e in zip(starts, ends, strict=True)}
