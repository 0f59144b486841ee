"""Studio benchmark: a real studio server on loopback, a 1000 × 1000 painting, 1000-px
strokes; the round trip from pointer-up (the request) to the changed window's PNG, against
synthesising and compositing the same stroke in-process (the baseline), then four
clients painting at once, then undo on the painting they made against replaying its log
(what an undo without the kept pixels costs), and the save of a 2000-stroke log after one
more stroke against serialising it all again (docs/studio.md)."""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path

import numpy as np

STROKE_LIBRARY = "dry_brush"
UNDOS = 5
SAVED_STROKES = 2000


def _wave(k: int) -> list[list[float]]:
    """A 1000-px sine stroke, shifted down by ``k``."""
    t = np.linspace(0, 1, 120)
    x, y = 80 + 840 * t, 120 + 7 * (k % 110) + 40 * np.sin(2 * np.pi * 1.3 * t)
    return np.stack([x, y], axis=1).round(2).tolist()


def _percentile(values: list[float], q: float) -> float:
    return float(np.percentile(np.array(values), q))


def _server(libraries: Path, paintings: Path):
    import socket

    import httpx

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    args = ["studio", "--libraries", str(libraries), "--paintings", str(paintings)]
    process = subprocess.Popen(
        [sys.executable, "-m", "pipeline", *args, "--port", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=os.environ.copy(),
    )
    url = f"http://127.0.0.1:{port}"
    for _ in range(300):
        try:
            if httpx.get(f"{url}/api/libraries", timeout=5).status_code == 200:
                return process, url
        except httpx.TransportError:
            time.sleep(0.2)
    process.kill()
    raise RuntimeError("the studio did not start")


def run(repeats: int = 20) -> int:
    """Median and p95 of the stroke round trip, one client and four at once."""
    import httpx

    from pipeline.library import latest_release, load
    from pipeline.runtime import Brush, Canvas

    libraries = Path("processed/libraries")
    if not (libraries / STROKE_LIBRARY).is_dir():
        print(f"no {STROKE_LIBRARY} release in {libraries}: run ./run demo first")
        return 2
    brush = Brush(load(latest_release(STROKE_LIBRARY, libraries)))
    canvas = Canvas(1000, 1000, "#fbfaf6")
    canvas.paint(brush.stroke(np.array(_wave(0)), width=50))  # warm-up
    base = []
    for k in range(repeats):
        start = time.perf_counter()
        canvas.paint(brush.stroke(np.array(_wave(k)), width=50))
        base.append(time.perf_counter() - start)
    with tempfile.TemporaryDirectory() as tmp:
        process, url = _server(libraries, Path(tmp))
        try:
            with httpx.Client(base_url=url, timeout=120) as http:
                http.post("/api/paintings", json={"name": "bench", "canvas": [1000, 1000]})
                stroke = {"tool": "brush", "library": STROKE_LIBRARY, "width": 50}

                def post(client, k: int) -> float:
                    body = {"stroke": {**stroke, "id": uuid.uuid4().hex, "points": _wave(k)}}
                    start = time.perf_counter()
                    response = client.post("/api/paintings/bench/strokes", json=body)
                    response.raise_for_status()
                    return time.perf_counter() - start

                post(http, 0)  # warm-up: the library opened, the painting replayed
                one = [post(http, k) for k in range(repeats)]
                many: list[float] = []

                def client(c: int) -> None:
                    with httpx.Client(base_url=url, timeout=120) as own:
                        many.extend(post(own, 1000 * c + k) for k in range(repeats // 2))

                threads = [threading.Thread(target=client, args=(c,)) for c in range(4)]
                for t in threads:
                    t.start()
                for t in threads:
                    t.join()
                document = http.get("/api/paintings/bench").json()
                laid = len(document["strokes"])
                undo = []
                for _ in range(UNDOS):
                    start = time.perf_counter()
                    http.post("/api/paintings/bench/undo").raise_for_status()
                    undo.append(time.perf_counter() - start)
            replay_seconds = _replay_seconds(document, libraries)
        finally:
            process.terminate()
            process.wait()
    expected = 1 + repeats + 4 * (repeats // 2)
    print(f"studio bench: 1000-px strokes on a 1000 x 1000 painting ({STROKE_LIBRARY})")
    print(
        f"  in-process synthesis + composite (baseline): median {statistics.median(base) * 1e3:.0f}"
        f" ms, p95 {_percentile(base, 95) * 1e3:.0f} ms"
    )
    print(
        f"  one client, request to changed window's PNG: median {statistics.median(one) * 1e3:.0f}"
        f" ms, p95 {_percentile(one, 95) * 1e3:.0f} ms (goal p95 <= 250 ms); "
        f"{statistics.median(one) / statistics.median(base):.2f}x the baseline"
    )
    print(
        f"  four clients at once: median {statistics.median(many) * 1e3:.0f} ms, p95 "
        f"{_percentile(many, 95) * 1e3:.0f} ms; strokes laid {laid} of {expected}"
    )
    print(
        f"  undo on that painting ({laid} strokes), request to changed window's PNG: median "
        f"{statistics.median(undo) * 1e3:.0f} ms over {UNDOS}; replaying its log (the "
        f"baseline): median {statistics.median(replay_seconds) * 1e3:.0f} ms of 3 "
        f"({statistics.median(replay_seconds) / statistics.median(undo):.0f}x)"
    )
    cached, whole = _save_seconds(SAVED_STROKES)
    print(
        f"  saving a {SAVED_STROKES}-stroke painting after one more stroke: median "
        f"{statistics.median(cached) * 1e3:.1f} ms; serialising the whole log again (the "
        f"baseline): {statistics.median(whole) * 1e3:.0f} ms "
        f"({statistics.median(whole) / statistics.median(cached):.0f}x)"
    )
    return 0 if laid == expected else 1


def _save_seconds(strokes: int, repeats: int = 5) -> tuple[list[float], list[float]]:
    """Seconds to write a painting of ``strokes`` 120-point strokes after one more stroke
    (each stroke's text kept, :meth:`Painting.dumps`), and to serialise it all again."""
    import json

    from pipeline.runtime.painting import parse_painting
    from pipeline.studio.store import _write

    rng = np.random.default_rng(0)
    ref = {"name": "ink", "version": "0.1.0", "manifest_sha256": "0" * 64}
    log = [
        {
            "tool": "brush",
            "library": "ink",
            "points": (rng.random((120, 2)) * 900).round(2).tolist(),
            "pressure": rng.random(120).round(3).tolist(),
            "width": 40,
        }
        for _ in range(strokes + repeats)
    ]
    obj = {"schema": 1, "canvas": [1000, 1000], "libraries": {"ink": ref}, "strokes": log}
    painting = parse_painting(obj, "bench painting")
    more = painting.strokes[strokes:]
    del painting.strokes[strokes:]
    cached, whole = [], []
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.json"
        _write(path, painting)
        for stroke in more:
            painting.strokes.append(stroke)
            start = time.perf_counter()
            _write(path, painting)
            cached.append(time.perf_counter() - start)
            start = time.perf_counter()
            json.dumps(painting.to_json(), sort_keys=True, separators=(",", ":"))
            whole.append(time.perf_counter() - start)
    return cached, whole


def _replay_seconds(document: dict, libraries: Path) -> list[float]:
    """Three replays of a painting's log in-process."""
    from pipeline.runtime.painting import open_libraries, parse_painting, replay

    painting = parse_painting(document, "bench painting")
    opened = open_libraries(painting, libraries)
    seconds = []
    for _ in range(3):
        start = time.perf_counter()
        replay(painting, opened)
        seconds.append(time.perf_counter() - start)
    return seconds
