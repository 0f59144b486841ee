"""Shared fixtures: simulated captures decoded once per test session."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest

from pipeline.checkout import clone_checkout, dvc_environment
from pipeline.hashing import sha256_tree

REPO = Path(__file__).resolve().parent.parent

# One job per stage: the suite already runs two pytest workers on two cores. The sample
# build "a" and tests/test_parallel.py use more, and check the outputs are the same.
os.environ.setdefault("PIPELINE_JOBS", "1")
TEST_DATA = REPO / "tests" / "data"
LIBRARY_SCHEMA = REPO / "docs" / "formats" / "library.schema.json"
"""Real files the tests read (licence and credit in its LICENSE.md)."""
REAL_SCAN = REPO / "raw" / "real_scan" / "brushstroke_sheet01_400dpi.jpg"
"""The real scan shipped as the session ``real_scan`` (raw/real_scan/LICENSE.md)."""

# Every (camera, illuminant) of the acceptance matrix, each with its own seed and pose.
CAPTURE_MATRIX = [
    ("Nikon 5100 (NPL)", "D65"),
    ("Nikon 5100 (NPL)", "A"),
    ("Nikon 5100 (NPL)", "FL11"),
    ("Sigma SDMerill (NPL)", "D65"),
    ("Sigma SDMerill (NPL)", "A"),
    ("Sigma SDMerill (NPL)", "FL11"),
]
MEDIA = ("dry_brush", "watercolour", "charcoal")
PAIRS_IN_CLONES = 2
"""Smear and smudge pairs painted per sheet in the sample session of a fresh clone."""


SLOW_FIXTURES = {
    "sample_builds": ("slow", "e2e"),
    "simulated_matrix": ("slow",),
    "browser": ("slow", "browser"),
    "charts": ("slow",),
    "smears": ("slow",),
    "smudged": ("slow",),
    "scan_outputs": ("slow", "e2e"),
}
"""Session and module fixtures that simulate, decode or build a whole session: a test that
uses one (directly or through another fixture) gets these markers."""


def pytest_configure(config: pytest.Config) -> None:
    for name, meaning in (
        (
            "slow",
            "simulates, decodes or builds whole sessions, or fits for half a minute"
            " (./run test -m 'not slow')",
        ),
        ("e2e", "runs the pipeline end to end: dvc repro in a fresh clone, a real scan"),
        ("browser", "drives the annotation UI in headless Chromium"),
    ):
        config.addinivalue_line("markers", f"{name}: {meaning}")


def pytest_itemcollected(item: pytest.Item) -> None:
    """Mark a test by the heavy fixtures it needs (:data:`SLOW_FIXTURES`), and every test
    under ``tests/e2e/`` as ``e2e``, before ``-m`` selects."""
    for fixture in getattr(item, "fixturenames", ()):
        for marker in SLOW_FIXTURES.get(fixture, ()):
            item.add_marker(marker)
    if "e2e" in item.path.relative_to(REPO / "tests").parts[:1]:
        item.add_marker("e2e")


@pytest.hookimpl(trylast=True)
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Make ``--dist loadgroup`` group again: pytest 9 keeps a node's id in ``_id``, while
    pytest-xdist 3.8 still appends the ``@group`` suffix to the old ``_nodeid``, so every
    ``xdist_group`` was ignored and each worker built the session fixtures (the sample
    builds, the capture matrix) again. A test without a group is grouped by its module, so
    a module-scoped fixture is built in one worker only. Only in xdist workers running
    loadgroup."""
    if not getattr(config.option, "loadgroup", False):
        return
    from _pytest.nodeid import coerce_node_id

    groups = {}
    for item in items:
        names = sorted({str(m.args[0]) for m in item.iter_markers("xdist_group") if m.args})
        names = names or [item.module.__name__.replace(".", "_")]
        groups[item] = "_".join(names)
        if "@" not in item.nodeid.rsplit("]", 1)[-1]:
            item._id = coerce_node_id(f"{item.nodeid}@{groups[item]}")
    # The longest groups first (./run test keeps this order: --no-loadscope-reorder), so
    # no worker starts one of them when the other has little left to do.
    items.sort(key=lambda item: LONGEST_FIRST.get(groups[item], len(LONGEST_FIRST)))


LONGEST_FIRST = {
    name: rank
    for rank, name in enumerate(
        (
            "builds",
            "matrix",
            "tests_test_session",
            "tests_interactions_test_smudge",
            "tests_pigment_test_fitting",
            "tests_interactions_test_stage",
            "tests_charts_test_stage",
            "tests_e2e_test_real_scan",
        )
    )
}
"""Test groups by how long they take (``--durations`` of ./run test), longest first."""


def imported(code: str, modules: tuple[str, ...]) -> list[str]:
    """Which of ``modules`` a fresh interpreter has loaded after running ``code``."""
    listing = f"print(json.dumps([m for m in {modules!r} if m in sys.modules]))"
    probe = f"{code}\nimport json, sys\n{listing}\n"
    result = subprocess.run(
        [sys.executable, "-c", probe], cwd=REPO, capture_output=True, text=True, check=True
    )
    import json

    return json.loads(result.stdout.strip().splitlines()[-1])


def run_pipeline(*args: str, cwd: Path = REPO) -> subprocess.CompletedProcess:
    """Run ``python -m pipeline ARGS`` in ``cwd`` with this process's environment; capture
    its output.

    The command runs as ``pipeline repro`` runs a stage (:mod:`pipeline.preforked`): in a
    child forked from a server that imported every command's modules once, which spares
    each of the suite's few hundred commands the second or so a fresh interpreter spends
    importing numpy, SciPy, OpenCV and colour-science. The child starts clean (the server
    runs no command code) and runs ``pipeline.cli.main`` on ``ARGS``, with what it
    prints and its exit status as ``python -m pipeline`` gives them. A test of what a
    fresh interpreter does (imports, start-up) starts one itself.
    """
    argv = [*map(str, args)]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    with _SERVER_LOCK, tempfile.TemporaryDirectory(prefix="run-pipeline-") as tmp:
        out, err = Path(tmp) / "stdout", Path(tmp) / "stderr"
        child = _stage_server().launch(argv, env, Path(cwd), out, err)
        try:
            child.wait(600)
        except subprocess.TimeoutExpired:
            os.kill(child.pid, signal.SIGKILL)
            raise subprocess.TimeoutExpired(["python", "-m", "pipeline", *argv], 600) from None
        text = {f: f.read_text(encoding="utf-8", errors="backslashreplace") for f in (out, err)}
    command = [sys.executable, "-m", "pipeline", *argv]
    return subprocess.CompletedProcess(command, child.returncode, text[out], text[err])


_SERVER_LOCK = threading.Lock()
_SERVER: list = []
"""This pytest process's stage server (started by the first :func:`run_pipeline`)."""


def _stage_server():
    from pipeline.cli import COMMANDS
    from pipeline.preforked import Preforked
    from pipeline.repro import preloaded_modules

    if not _SERVER or _SERVER[0].process.poll() is not None:
        _SERVER[:] = [Preforked(preloaded_modules(set(COMMANDS)), REPO)]
    return _SERVER[0]


@pytest.fixture(scope="session")
def simulated_matrix(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """Six simulated sheets (2 cameras × D65, A, FL11; tilt up to 25°), decoded.

    Returns the truth folder and the decoded folder.
    """
    from pipeline.simulate.capture import simulate_capture

    root = tmp_path_factory.mktemp("matrix")
    for k, (camera, illuminant) in enumerate(CAPTURE_MATRIX):
        simulate_capture(
            root / "raw",
            medium=MEDIA[k % 3],
            seed=100 + k,
            camera=camera,
            illuminant=illuminant,
            tilt_max_deg=25.0,
        )
    result = run_pipeline("decode", root / "raw", "--out", root / "decoded")
    assert result.returncode == 0, result.stderr
    return root / "raw", root / "decoded"


def dvc(*args: str, cwd: Path, fails: bool = False) -> str:
    """Run ``dvc ARGS`` in ``cwd``; fail the test with its output if it fails (or, with
    ``fails``, if it succeeds); return all it printed."""
    result = subprocess.run(
        [sys.executable, "-m", "dvc", *args],
        cwd=cwd,
        env=dvc_environment(),
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert (result.returncode != 0) == fails, result.stdout + result.stderr
    return result.stdout + result.stderr


def fresh_clone(target: Path) -> Path:
    """The repo's tracked and unignored files in a new git repo, with a small sample session.

    Two shape-like libraries (charcoal, the decorative vine), two pairs per smear and smudge
    sheet, one pen library of one page and a fixed K = 3 for the pigment library's KM model
    keep the build short; every stage still runs. (The choice of K costs a release 10 s
    more; tests/charts/test_stage.py releases with it, twice, and compares the bytes.)
    """

    def smaller_sample(params: dict) -> None:
        params["sample"]["media"] = ["charcoal"]
        params["sample"]["decorative"] = ["vine"]
        params["sample"]["pairs_per_sheet"] = PAIRS_IN_CLONES
        params["libraries"] = {k: params["libraries"][k] for k in ("charcoal", "vine")}
        params["sample_pen"].update(artists=["ada"], pages=["pangram"])
        params["pens"] = {"pen_ada": params["pens"]["pen_ada"]}
        for section in ("libraries", "smears", "smudges", "pigments", "pens"):
            for library in params[section].values():  # tests name the first release 0.1.0
                library["version"] = "0.1.0"
        params["sessions"] = {"sample": params["sessions"]["sample"]}
        params["charts"]["k"] = 3

    return clone_checkout(REPO, target, smaller_sample)


@pytest.fixture(scope="session")
def sample_builds(tmp_path_factory) -> dict[str, tuple[Path, str, dict[str, dict[str, str]]]]:
    """Two independent fresh clones, each built from scratch (the two at once): "a" by
    ``python -m pipeline repro --jobs 2`` (independent stages at the same time, each with its
    share of two jobs), "b" by ``dvc repro`` with one job per stage.

    Returns ``{"a": (clone, repro stdout, digests), "b": (...)}``, ``digests`` the sha256
    of every file of the sample session and of the stage outputs (by folder, then path),
    taken before any test runs.
    """
    root = tmp_path_factory.mktemp("builds")
    clones = {k: fresh_clone(root / k) for k in ("a", "b")}
    commands = {"a": ["-m", "pipeline", "repro", "--jobs", "2"], "b": ["-m", "dvc", "repro"]}
    runs = {
        k: subprocess.Popen(
            [sys.executable, *commands[k]],
            cwd=c,
            env=dvc_environment(PIPELINE_JOBS="1") if k == "b" else dvc_environment(),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        for k, c in clones.items()
    }
    start = time.perf_counter()
    outputs = {k: p.communicate(timeout=900)[0] for k, p in runs.items()}
    print(f"\ntwo sample builds from scratch (in parallel): {time.perf_counter() - start:.0f} s")
    for k, p in runs.items():
        assert p.returncode == 0, outputs[k][-4000:]
    return {
        k: (
            c,
            outputs[k],
            {d: sha256_tree(c / d) for d in ("raw/sample", "raw/sample_pen", "processed")},
        )
        for k, c in clones.items()
    }


def free_port() -> int:
    """A TCP port free on loopback right now."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class PipelineServer:
    """``python -m pipeline COMMAND ARGS`` (a web server) in a subprocess on a free loopback
    port (real uvicorn), up once ``/api/libraries`` answers."""

    def __init__(self, command: str, *args: object, token: str | None = None):
        import httpx

        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.token = token
        args = (*args, "--port", str(self.port), *(["--token", token] if token else []))
        self.process = subprocess.Popen(
            [sys.executable, "-m", "pipeline", command, *map(str, args)],
            cwd=REPO,
            env={**os.environ, "PYTHONPATH": str(REPO)},
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise RuntimeError(f"the server exited: {self.process.stdout.read()}")
            try:
                if httpx.get(f"{self.url}/api/libraries", headers=headers).status_code == 200:
                    return
            except httpx.TransportError:
                pass
            time.sleep(0.2)
        self.stop()
        raise RuntimeError("the server did not answer within 90 s")

    def stop(self, kill: bool = False) -> None:
        """Stop the server (SIGKILL with ``kill``: no chance to finish anything)."""
        if self.process.poll() is None:
            self.process.kill() if kill else self.process.terminate()
        self.process.wait(timeout=30)


class ServerProcess(PipelineServer):
    """``python -m pipeline serve``: the annotation server of ``masks`` and ``annotations``."""

    def __init__(self, masks: Path, annotations: Path, *extra: str, token: str | None = None):
        super().__init__(
            "serve", "--masks", masks, "--annotations", annotations, *extra, token=token
        )


@pytest.fixture(scope="session")
def annotation_data(simulated_matrix, tmp_path_factory) -> dict:
    """The masks of one simulated dry-brush sheet as library ``dry_brush``, with true spines.

    Returns ``{"masks": masks root, "library": folder, "truth": {exemplar_id: (n, 2)
    visible true spine in exemplar px}}``.
    """
    import json

    from pipeline.evaluation.mask_eval import true_exemplar, visible_true_spine

    truth_dir, decoded = simulated_matrix
    root = tmp_path_factory.mktemp("annotation")
    exr = next(p for p in sorted(decoded.glob("*.exr")) if p.stem.split("-")[1] == "dry_brush")
    library = root / "mask" / "dry_brush"
    result = run_pipeline("mask", exr, "--matte", "opaque", "--out", library)
    assert result.returncode == 0, result.stderr
    truth = {}
    for folder in sorted(p for p in library.iterdir() if (p / "exemplar.json").is_file()):
        record = json.loads((folder / "exemplar.json").read_text())
        truth[folder.name] = visible_true_spine(true_exemplar(truth_dir, record), record)
    return {"masks": root / "mask", "library": library, "truth": truth}
