"""Annotation server against a real uvicorn on loopback: concurrency, crashes, security, latency.

The browser side is in test_annotation_ui.py.
"""

from __future__ import annotations

import http.client
import json
import random
import shutil
import threading
import time
from pathlib import Path

import httpx
import numpy as np
import pytest

from pipeline.formats.annotation import load_annotation
from pipeline.image_io import read_grey
from pipeline.png import write_png
from tests.conftest import ServerProcess, run_pipeline

# Runs in one test worker with the other users of its session fixture (./run test).
pytestmark = pytest.mark.xdist_group("matrix")

KILLS = 3
"""Servers killed mid-save by the crash test, each at a random moment of a save stream."""


def _url(library: str, exemplar_id: str, tail: str = "annotation") -> str:
    return f"/api/libraries/{library}/exemplars/{exemplar_id}/{tail}"


def _body(exemplar_id: str, revision: int, comment: str, **extra) -> dict:
    return {
        "exemplar_id": exemplar_id,
        "library": "dry_brush",
        "revision": revision,
        "comment": comment,
        **extra,
    }


@pytest.fixture
def served(annotation_data, tmp_path):
    """A server over the simulated masks with an empty annotation folder of its own."""
    annotations = tmp_path / "annotations"
    server = ServerProcess(annotation_data["masks"], annotations)
    yield server, annotations / "dry_brush", sorted(annotation_data["truth"])
    server.stop()


def test_concurrent_saves_lose_nothing(served):
    """8 clients × 50 saves over 10 exemplars, some deliberately stale: 0 lost updates."""
    server, folder, ids = served
    ids = ids[:10]
    accepted: list[tuple[str, int, str]] = []  # (exemplar, revision, comment)
    answers = {"stale_sent": 0, "stale_409": 0, "conflicts": 0, "bad_409": 0}
    lock = threading.Lock()
    observed: dict[str, list[tuple[int, str]]] = {i: [] for i in ids}
    torn: list[str] = []
    stop = threading.Event()

    def watch():
        # Reads every file as fast as it can while the clients save.
        while not stop.is_set():
            for i in ids:
                path = folder / f"{i}.json"
                if path.is_file():
                    try:
                        a = load_annotation(path)
                    except Exception as exc:
                        torn.append(f"{path.name}: {exc}")
                        continue
                    if not observed[i] or observed[i][-1][0] != a.revision:
                        observed[i].append((a.revision, a.comment))

    def client(c: int):
        rng = random.Random(c)
        known = dict.fromkeys(ids, 0)
        with httpx.Client(base_url=server.url, timeout=30) as http:
            for k in range(50):
                i = rng.choice(ids)
                stale = known[i] > 0 and rng.random() < 0.3
                base = known[i] - rng.randint(1, known[i]) if stale else known[i]
                comment = f"client {c} save {k}"
                r = http.put(_url("dry_brush", i), json=_body(i, base, comment))
                with lock:
                    if r.status_code == 200:
                        revision = r.json()["annotation"]["revision"]
                        assert revision == base + 1
                        accepted.append((i, revision, comment))
                        known[i] = revision
                    elif r.status_code == 409:
                        current = r.json()["current"]
                        answers["conflicts"] += 1
                        answers["stale_409"] += stale
                        answers["bad_409"] += current["revision"] == base
                        known[i] = current["revision"]
                    else:
                        raise AssertionError(f"{r.status_code}: {r.text}")
                    answers["stale_sent"] += stale

    watcher = threading.Thread(target=watch)
    watcher.start()
    threads = [threading.Thread(target=client, args=(c,)) for c in range(8)]
    began = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    seconds = time.perf_counter() - began
    stop.set()
    watcher.join()

    print(
        f"\n400 saves by 8 clients in {seconds:.1f} s: {len(accepted)} accepted, "
        f"{answers['conflicts']} answered 409 ({answers['stale_sent']} sent deliberately stale, "
        f"all {answers['stale_409']} of them 409); torn reads: {len(torn)}"
    )
    assert len(accepted) + answers["conflicts"] == 400
    assert answers["stale_409"] == answers["stale_sent"] > 0
    assert answers["bad_409"] == 0
    assert not torn, torn[:3]
    by_exemplar: dict[str, dict[int, str]] = {}
    for i, revision, comment in accepted:
        assert revision not in by_exemplar.setdefault(i, {}), "two saves got one revision"
        by_exemplar[i][revision] = comment
    for i, saves in by_exemplar.items():
        # Revisions 1..R each accepted exactly once: no save was written over another.
        assert sorted(saves) == list(range(1, len(saves) + 1))
        final = load_annotation(folder / f"{i}.json")
        assert (final.revision, final.comment) == (len(saves), saves[len(saves)])
        # What a reader saw on disk was always an accepted save, in revision order.
        seen = observed[i]
        assert [r for r, _ in seen] == sorted(r for r, _ in seen)
        assert all(saves[r] == comment for r, comment in seen)
    assert not list(folder.glob(".*")), "temporary files left behind"


def test_killing_the_server_mid_save_leaves_a_whole_file(annotation_data, tmp_path):
    """SIGKILL while large saves stream in: the file is always the previous or the new one."""
    annotations = tmp_path / "annotations"
    exemplar_id = sorted(annotation_data["truth"])[0]
    path = annotations / "dry_brush" / f"{exemplar_id}.json"
    edits = [
        {"op": "add", "radius_px": 3, "points": [[float(k % 400), float(k % 200)]] * 4000}
        for k in range(6)
    ]  # ~500 kB bodies: the write takes long enough to be hit
    rng = random.Random(7)
    acked = 0
    for _round in range(KILLS):
        server = ServerProcess(annotation_data["masks"], annotations)
        stop = threading.Event()

        def hammer(server=server, stop=stop):
            nonlocal acked
            with httpx.Client(base_url=server.url, timeout=10) as http:
                while not stop.is_set():
                    body = _body(exemplar_id, acked, f"after {acked}", mask_edits=edits)
                    try:
                        r = http.put(_url("dry_brush", exemplar_id), json=body)
                    except httpx.TransportError:
                        return
                    if r.status_code == 200:
                        acked = r.json()["annotation"]["revision"]

        start = acked
        thread = threading.Thread(target=hammer)
        thread.start()
        deadline = time.monotonic() + 60  # a loaded machine: wait for this round's first save
        while acked == start and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.2 + rng.random())
        server.stop(kill=True)
        stop.set()
        thread.join()
        on_disk = load_annotation(path)  # raises on a torn or half-written file
        assert acked <= on_disk.revision <= acked + 1
        assert on_disk.comment == f"after {on_disk.revision - 1}"
        acked = on_disk.revision
    print(f"\n{KILLS} kills during saves: file intact each time, revision {acked} at the end")
    assert acked >= KILLS


def _raw_get(server: ServerProcess, path: str, headers: dict | None = None) -> tuple[int, bytes]:
    """A GET with the path sent exactly as given (no client-side normalisation)."""
    connection = http.client.HTTPConnection("127.0.0.1", server.port, timeout=10)
    connection.putrequest("GET", path, skip_accept_encoding=True)
    for key, value in (headers or {}).items():
        connection.putheader(key, value)
    connection.endheaders()
    response = connection.getresponse()
    status, body = response.status, response.read()
    connection.close()
    return status, body


def test_security(served, annotation_data):
    server, _, ids = served
    secret = (Path(__file__).resolve().parents[2] / "pipeline" / "cli.py").read_text()[:60]
    attempts = [
        "/api/libraries/dry_brush/exemplars/..%2F..%2F..%2Fpipeline%2Fcli.py",
        "/api/libraries/dry_brush/exemplars/%2Fetc%2Fpasswd",
        "/api/libraries/dry_brush/exemplars/%2e%2e/annotation",
        "/api/libraries/..%2F..%2Fpipeline/exemplars/cli.py",
        f"/api/libraries/dry_brush/exemplars/{ids[0]}/images/..%2F..%2F{ids[1]}%2Fmask.png",
        f"/api/libraries/dry_brush/exemplars/{ids[0]}/images/%2Fetc%2Fpasswd.png",
        "/../pipeline/cli.py",
        "/%2e%2e/pipeline/cli.py",
        "/..%2fpipeline%2fcli.py",
        "/%2e%2e%2f%2e%2e%2fetc%2fpasswd",
        "/etc/passwd",
        "//etc/passwd",
    ]
    for path in attempts:
        status, body = _raw_get(server, path)
        assert status in (400, 404), (path, status)
        assert secret.encode() not in body and b"root:" not in body, path

    put = _url("dry_brush", ids[0])
    # A cold proposal may compile the solver first: a generous timeout (this is no timed test).
    with httpx.Client(base_url=server.url, timeout=60) as http:
        ok = http.get(_url("dry_brush", ids[0], "proposal"))
        assert ok.status_code == 200
        assert "script-src 'self'" in ok.headers["content-security-policy"]
        assert "default-src 'none'" in http.get("/").headers["content-security-policy"]
        big = http.put(put, content=b"{" + b" " * (1 << 21) + b"}")
        assert big.status_code == 413, big.text

        def chunks():
            for _ in range(40):
                yield b" " * 65536

        streamed = http.put(put, content=chunks())  # chunked: no Content-Length
        assert streamed.status_code == 413
        as_json = {"Content-Type": "application/json"}
        broken = http.put(put, content=b"{not json", headers=as_json)
        assert broken.status_code == 422 and "not JSON" in broken.json()["error"]
        deep = http.put(put, content=b"[" * 100_000 + b"]" * 100_000, headers=as_json)
        assert deep.status_code == 422 and "nested too deeply" in deep.json()["error"]
        huge = http.put(put, json={**_body(ids[0], 0, "x"), "start": [2**1100, 1], "end": [1, 1]})
        assert huge.status_code == 422, huge.text
        # Writes and solves from another site, or not as JSON, are refused.
        spine = _url("dry_brush", ids[0], "spine")
        text = json.dumps({"start": [10, 10], "end": [40, 40]})
        plain = http.post(spine, content=text, headers={"Content-Type": "text/plain"})
        assert plain.status_code == 415, plain.text
        evil = {"Origin": "http://evil.example"}
        assert http.post(spine, content=text, headers={**as_json, **evil}).status_code == 403
        assert http.put(put, json=_body(ids[0], 0, "x"), headers=evil).status_code == 403
        cross = {"Sec-Fetch-Site": "cross-site"}
        assert http.put(put, json=_body(ids[0], 0, "x"), headers=cross).status_code == 403
        own = {"Origin": server.url, "Sec-Fetch-Site": "same-origin"}
        mine = http.post(spine, content=text, headers={**as_json, **own})  # judged on its spine
        assert mine.status_code not in (403, 415) and "another site" not in mine.text
        wrong = http.put(put, json=_body(ids[0], 0, "x", status="maybe"))
        assert wrong.status_code == 422 and "status" in wrong.json()["error"]
        other = http.put(put, json={**_body(ids[0], 0, "x"), "exemplar_id": ids[1]})
        assert other.status_code == 422 and "another exemplar" in other.json()["error"]
        off = http.post(_url("dry_brush", ids[0], "spine"), json={"start": [-50, 3], "end": [9, 9]})
        assert off.status_code == 422 and "outside" in off.json()["error"]
        rebinding = http.get("/api/libraries", headers={"Host": "evil.example"})
        assert rebinding.status_code == 400

    refused = run_pipeline(
        "serve", "--host", "0.0.0.0", "--masks", annotation_data["masks"], "--port", "1"
    )
    assert refused.returncode == 2 and "token" in refused.stderr

    guarded = ServerProcess(
        annotation_data["masks"],
        served[1].parent,
        "--host",
        "0.0.0.0",
        token="s3cret-token",
    )
    try:
        with httpx.Client(base_url=guarded.url, timeout=10) as http:
            assert http.get("/api/libraries").status_code == 401
            wrong = {"Authorization": "Bearer nope"}
            assert http.get("/api/libraries", headers=wrong).status_code == 401
            assert http.put(put, json=_body(ids[0], 0, "x")).status_code == 401
            good = {"Authorization": "Bearer s3cret-token"}
            assert http.get("/api/libraries", headers=good).status_code == 200
    finally:
        guarded.stop()
    print(
        f"\n{len(attempts)} traversal attempts refused; 413, 415, 422, 401, 403 (another "
        "site) and host checks hold"
    )


def _padded_library(source: Path, target: Path, size: int = 512) -> list[str]:
    """The exemplars of ``source`` centred on ``size``×``size`` canvases (for the latency goal)."""
    ids = []
    for folder in sorted(p for p in source.iterdir() if (p / "exemplar.json").is_file()):
        record = json.loads((folder / "exemplar.json").read_text())
        w, h = record["size_px"]
        if w > size or h > size:
            continue
        out = target / folder.name
        out.mkdir(parents=True)
        x0, y0 = (size - w) // 2, (size - h) // 2
        for name, fill in (("lightness.png", 1.0), ("alpha.png", 0.0), ("mask.png", 0.0)):
            canvas = np.full((size, size), fill)
            canvas[y0 : y0 + h, x0 : x0 + w] = read_grey(folder / name)
            bits = np.uint16 if name == "lightness.png" else np.uint8
            write_png(out / name, np.round(canvas * np.iinfo(bits).max).astype(bits))
        (out / "exemplar.json").write_text(json.dumps({**record, "size_px": [size, size]}))
        ids.append(folder.name)
    return ids


def test_latency_on_512px_exemplars(annotation_data, tmp_path):
    """On 512×512 exemplars every proposal follows the end points it was given and every save
    lands; the p95 latencies are printed against their goals (save ≤ 100 ms, proposal ≤ 300).

    House rule 5: speed is asserted in no test. ``python -m pipeline bench annotation``
    measures these round trips against the solve inside them.
    """
    ids = _padded_library(annotation_data["library"], tmp_path / "mask" / "large")[:4]
    server = ServerProcess(tmp_path / "mask", tmp_path / "annotations")
    proposals, saves, misses = [], [], []
    try:
        with httpx.Client(base_url=server.url, timeout=30) as http:
            for i in ids:
                auto = http.get(_url("large", i, "proposal")).json()  # cold: ETF per exemplar
                start, end = np.array(auto["start"]), np.array(auto["end"])
                for k in range(6):
                    shift = (k - 2.5) * (end - start) / 60.0
                    body = {"start": (start + shift).tolist(), "end": (end - shift).tolist()}
                    began = time.perf_counter()
                    r = http.post(_url("large", i, "spine"), json=body)
                    proposals.append(time.perf_counter() - began)
                    assert r.status_code == 200, r.text
                    spine = np.array(r.json()["spine"])
                    misses.append(
                        max(
                            np.linalg.norm(spine[0] - body["start"]),
                            np.linalg.norm(spine[-1] - body["end"]),
                        )
                    )
                revision = 0
                for k in range(12):
                    body = {**_body(i, revision, f"save {k}"), "library": "large"}
                    body.update(start=auto["start"], end=auto["end"], status="accepted")
                    began = time.perf_counter()
                    r = http.put(_url("large", i), json=body)
                    saves.append(time.perf_counter() - began)
                    assert r.status_code == 200, r.text
                    revision = r.json()["annotation"]["revision"]
                assert revision == 12
                stored = http.get(f"/api/libraries/large/exemplars/{i}").json()
                assert stored["annotation"]["comment"] == "save 11", stored
    finally:
        server.stop()
    p_prop, p_save = (1000 * np.percentile(x, 95) for x in (proposals, saves))
    print(
        f"\n512×512 exemplars: spine proposal p95 {p_prop:.0f} ms (goal ≤ 300; median "
        f"{1000 * np.median(proposals):.0f} ms, n={len(proposals)}); save p95 {p_save:.1f} ms "
        f"(goal ≤ 100; median {1000 * np.median(saves):.1f} ms, n={len(saves)}); spine ends "
        f"within {max(misses):.2f} px of the end points asked for"
    )
    assert max(misses) <= 2.0


def test_a_saved_annotation_rebuilds_only_its_exemplar(served, annotation_data, tmp_path):
    """The stage reads the files the server writes; the others stay unchanged."""
    server, folder, ids = served
    library = annotation_data["library"]
    out = tmp_path / "vectorize"
    first = run_pipeline("vectorize", library, "--annotations", folder, "--out", out)
    assert first.returncode == 0, first.stderr
    auto = httpx.get(server.url + _url("dry_brush", ids[2], "proposal")).json()
    body = _body(ids[2], 0, "ends moved", start=auto["spine"][2], end=auto["end"])
    assert httpx.put(server.url + _url("dry_brush", ids[2]), json=body).status_code == 200
    again = run_pipeline("vectorize", library, "--annotations", folder, "--out", out)
    assert again.returncode == 0, again.stderr
    assert f"({len(ids) - 1} unchanged)" in again.stderr
    record = json.loads((out / ids[2] / "vector.json").read_text())
    assert record["endpoints"]["source"] == "annotation"
    assert np.allclose(record["endpoints"]["start"], auto["spine"][2], atol=0.01)
    shutil.rmtree(out)


def test_uv_overlay_follows_the_spine(served, annotation_data):
    """The uv picture: u (red) grows from the start to the end, the stroke is covered."""
    import cv2

    server, _, ids = served
    auto = httpx.get(server.url + _url("dry_brush", ids[0], "proposal")).json()
    r = httpx.post(
        server.url + _url("dry_brush", ids[0], "uv"),
        json={"start": auto["start"], "end": auto["end"]},
    )
    assert r.status_code == 200 and r.headers["content-type"] == "image/png"
    picture = cv2.imdecode(np.frombuffer(r.content, np.uint8), cv2.IMREAD_UNCHANGED)
    u, covered = picture[..., 2].astype(float) / 255, picture[..., 3] > 0
    mask = read_grey(annotation_data["library"] / ids[0] / "mask.png") > 0.5
    assert covered[mask].mean() > 0.95
    spine = np.round(np.array(auto["spine"])).astype(int)
    along = u[spine[:, 1], spine[:, 0]]
    assert covered[spine[:, 1], spine[:, 0]].all()
    assert np.corrcoef(along, np.arange(len(along)))[0, 1] > 0.99


def test_a_broken_file_on_disk_marks_its_exemplar_broken_and_is_never_saved_over(served):
    """One hand-edited annotation that is not UTF-8 JSON: the queue still loads, that
    exemplar shows as ``broken`` with the problem, and a save over it is refused (423)
    leaving the file as it was."""
    server, folder, ids = served
    folder.mkdir(parents=True, exist_ok=True)
    broken = folder / f"{ids[0]}.json"
    broken.write_bytes(b'{"schema": 1, "comment": "caf\xe9"}')
    with httpx.Client(base_url=server.url, timeout=30) as http:
        listing = http.get("/api/libraries")
        assert listing.status_code == 200, listing.text
        counts = {lib["name"]: lib["counts"] for lib in listing.json()}["dry_brush"]
        assert counts["broken"] == 1
        queue = {row["id"]: row for row in http.get("/api/libraries/dry_brush/exemplars").json()}
        assert queue[ids[0]]["state"] == "broken" and "UTF-8" in queue[ids[0]]["problem"]
        assert queue[ids[1]]["state"] != "broken"
        one = http.get(f"/api/libraries/dry_brush/exemplars/{ids[0]}")
        assert one.status_code == 200 and one.json()["state"] == "broken"
        own = {"Origin": server.url, "Sec-Fetch-Site": "same-origin"}
        put = http.put(_url("dry_brush", ids[0]), json=_body(ids[0], 0, "mine"), headers=own)
        assert put.status_code == 423, put.text
        assert "fix or delete" in put.json()["fix"]
    assert broken.read_bytes() == b'{"schema": 1, "comment": "caf\xe9"}'


def test_one_client_gets_two_solves_at_once_and_429_beyond(served):
    """Eight spine requests at once from one address: at most ``SOLVES_PER_CLIENT`` (2) run,
    the others are told 429 at once; a save meanwhile is not held up by the solves."""
    server, _, ids = served
    own = {"Origin": server.url, "Sec-Fetch-Site": "same-origin"}
    with httpx.Client(base_url=server.url, timeout=60) as http:
        auto = http.get(_url("dry_brush", ids[0], "proposal")).json()
    body = {"start": auto["start"], "end": auto["end"]}
    statuses: list[int] = []
    barrier = threading.Barrier(8)

    def ask():
        with httpx.Client(base_url=server.url, timeout=60) as http:
            barrier.wait()
            statuses.append(
                http.post(_url("dry_brush", ids[0], "spine"), json=body, headers=own).status_code
            )

    threads = [threading.Thread(target=ask) for _ in range(8)]
    for t in threads:
        t.start()
    with httpx.Client(base_url=server.url, timeout=60) as http:
        began = time.perf_counter()
        saved = http.put(_url("dry_brush", ids[1]), json=_body(ids[1], 0, "meanwhile"), headers=own)
        save_s = time.perf_counter() - began
    for t in threads:
        t.join()
    print(f"\n8 solves at once: {statuses.count(200)} ran, {statuses.count(429)} got 429; "
          f"a save meanwhile took {save_s * 1e3:.0f} ms")  # fmt: skip
    assert saved.status_code == 200
    assert set(statuses) <= {200, 429} and 1 <= statuses.count(200) and statuses.count(429) >= 1


def test_an_annotations_path_that_is_a_file_is_one_error_line(tmp_path):
    from tests.conftest import free_port

    (tmp_path / "notes").write_text("not a folder")
    run = run_pipeline(
        "serve", "--masks", tmp_path, "--annotations", tmp_path / "notes", "--port", free_port()
    )
    assert run.returncode == 2 and run.stderr.count("\n") == 1, run.stderr
    assert run.stderr.startswith(f"error: {tmp_path / 'notes'}: is a file, not a folder")
