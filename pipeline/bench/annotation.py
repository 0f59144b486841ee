"""Annotation benchmark: server round trips against the spine solve inside them."""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

from pipeline.bench.timing import bench_masks


def run(repeats: int = 6) -> int:
    """Annotation server round trips on 512 × 512 exemplars against the solve inside them.

    A real ``python -m pipeline serve`` on a loopback port: per exemplar a cold proposal,
    then ``repeats`` spine requests with moved end points and ``2 × repeats`` saves. The
    baseline is the spine solve each response reports having taken, so the ratio is what
    HTTP, JSON and the server add. Goals (issue 7): p95 of a proposal ≤ 300 ms, of a save
    ≤ 100 ms.
    """
    import http.client
    import socket
    import subprocess
    import sys

    import numpy as np

    def request(conn, method: str, url: str, body: dict | None = None) -> tuple[float, dict]:
        began = time.perf_counter()
        conn.request(method, url, json.dumps(body) if body else None,
                     {"Content-Type": "application/json"})  # fmt: skip
        response = conn.getresponse()
        payload = json.loads(response.read())
        if response.status != 200:
            raise RuntimeError(f"{method} {url}: {response.status} {payload}")
        return time.perf_counter() - began, payload

    with tempfile.TemporaryDirectory() as tmp:
        ids = bench_masks(Path(tmp) / "masks", 4)
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        server = subprocess.Popen(
            [sys.executable, "-m", "pipeline", "serve", "--masks", f"{tmp}/masks",
             "--annotations", f"{tmp}/annotations", "--port", str(port)],
            stderr=subprocess.DEVNULL,
        )  # fmt: skip
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
        try:
            for _ in range(300):
                try:
                    request(conn, "GET", "/api/libraries")
                    break
                except (ConnectionError, http.client.HTTPException):
                    conn.close()
                    time.sleep(0.1)
            rounds, solves, saves, colds = [], [], [], []
            for i in ids:
                base = f"/api/libraries/bench/exemplars/{i}"
                t_cold, auto = request(conn, "GET", f"{base}/proposal")
                colds.append(t_cold)
                start, end = np.array(auto["start"]), np.array(auto["end"])
                for k in range(repeats):
                    shift = (k - (repeats - 1) / 2) * (end - start) / 60.0
                    body = {"start": (start + shift).tolist(), "end": (end - shift).tolist()}
                    t, answer = request(conn, "POST", f"{base}/spine", body)
                    rounds.append(t)
                    solves.append(answer["seconds"])
                revision = 0
                for k in range(2 * repeats):
                    body = {"exemplar_id": i, "library": "bench", "revision": revision,
                            "comment": f"save {k}", "status": "accepted",
                            "start": auto["start"], "end": auto["end"]}  # fmt: skip
                    t, answer = request(conn, "PUT", f"{base}/annotation", body)
                    saves.append(t)
                    revision = answer["annotation"]["revision"]
        finally:
            conn.close()
            server.terminate()
            server.wait(timeout=30)

    def ms(x: list[float], q: float) -> float:
        return 1000 * float(np.percentile(x, q))

    print(f"annotation bench: {len(ids)} exemplars of 512 x 512 through a real server")
    print(f"  cold proposal (edge tangent flow + solve): median {ms(colds, 50):.0f} ms")
    print(f"  spine proposal round trip: median {ms(rounds, 50):.0f} ms, "
          f"p95 {ms(rounds, 95):.0f} ms (goal p95 <= 300), n={len(rounds)}")  # fmt: skip
    print(f"  baseline, the solve inside it: median {ms(solves, 50):.0f} ms, "
          f"p95 {ms(solves, 95):.0f} ms")  # fmt: skip
    print(f"  ratio round trip / solve (medians): {np.median(rounds) / np.median(solves):.2f}")
    print(f"  save round trip: median {ms(saves, 50):.1f} ms, p95 {ms(saves, 95):.1f} ms "
          f"(goal p95 <= 100), n={len(saves)}")  # fmt: skip
    return 0
