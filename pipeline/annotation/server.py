"""The annotation server: exemplar queue, pictures, spine proposals and revision-checked saves.

``python -m pipeline serve`` runs :func:`create_app` under uvicorn (docs/architecture.md §4).
API (JSON unless said otherwise; every error is ``{"error": ..., "fix": ...}``):

- ``GET /api/libraries``: libraries with their exemplar counts per state;
- ``GET /api/libraries/{library}/exemplars``: the queue (id, state, size, revision);
- ``GET /api/libraries/{library}/exemplars/{id}``: one exemplar and its annotation
  (a fresh one at revision 0 when none is saved);
- ``GET .../{id}/images/{colour|mask|alpha}.png``: the exemplar's pictures (PNG);
- ``GET .../{id}/proposal``: the automatic end points and their spine;
- ``POST .../{id}/spine``: spine, ribs and outline for a partial annotation (end points,
  a rough polyline, mask edits); ``POST .../{id}/uv`` its uv field as a PNG;
- ``PUT .../{id}/annotation``: save; the body's ``revision`` is the revision it was based
  on. 200 with the saved annotation, 409 with the current one when that is stale,
  422 when the body breaks the schema, 413 over 1 MB.

Hardening (:mod:`pipeline.web`): exemplars are looked up in the index by name (no path is
built from a request), bodies are capped, responses carry a Content-Security-Policy,
loopback binds accept only loopback host names (DNS rebinding), and with a token every
``/api`` call needs ``Authorization: Bearer <token>``.
"""

from __future__ import annotations

import json
import threading
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from fastapi import FastAPI, Request
from fastapi.responses import Response
from starlette.concurrency import run_in_threadpool

from pipeline.annotation.index import STATES, ExemplarEntry, ExemplarIndex, state_of
from pipeline.annotation.spine_service import SpineService, exemplar_picture
from pipeline.annotation.store import AnnotationStore, StaleRevisionError
from pipeline.errors import InputError
from pipeline.formats.annotation import (
    SCHEMA_VERSION,
    Annotation,
    AnnotationError,
    parse_annotation,
)
from pipeline.png import png_bytes
from pipeline.web import ApiError, bind_refusal, harden, is_loopback, mount_pages, run_server

UI_DIR = Path(__file__).resolve().parents[2] / "annotation_ui"

SOLVES_PER_CLIENT = 2
"""Spine solves and uv pictures one client address may have running at once: one client
cannot take every core from the others (a large exemplar's solve is seconds of CPU)."""

T = TypeVar("T")


class SolveLimit:
    """Counts the solves running per client; refuses one beyond :data:`SOLVES_PER_CLIENT`."""

    def __init__(self, per_client: int = SOLVES_PER_CLIENT) -> None:
        self.per_client = per_client
        self._running: Counter[str] = Counter()
        self._lock = threading.Lock()

    async def run(self, request: Request, work: Callable[..., T], *args) -> T:
        """``work(*args)`` in a worker thread (the event loop keeps serving saves), or 429."""
        client = request.client.host if request.client else "?"
        with self._lock:
            if self._running[client] >= self.per_client:
                raise ApiError(
                    429,
                    f"{self.per_client} solves of this client are running",
                    "wait for them (the UI retries by itself)",
                )
            self._running[client] += 1
        try:
            return await run_in_threadpool(work, *args)
        finally:
            with self._lock:
                self._running[client] -= 1


def create_app(
    index: ExemplarIndex,
    store: AnnotationStore,
    service: SpineService,
    *,
    token: str | None = None,
    loopback_only: bool = True,
) -> FastAPI:
    """The annotation web app (API under ``/api``, the front end at ``/``)."""
    app = FastAPI(title="exemplar annotation", docs_url=None, redoc_url=None, openapi_url=None)
    harden(app, token, loopback_only, "annotation page itself")
    solves = SolveLimit()

    def entry(library: str, exemplar_id: str) -> ExemplarEntry:
        try:
            return index.get(library, exemplar_id)
        except KeyError:
            index.refresh()
        try:
            return index.get(library, exemplar_id)
        except KeyError:
            raise ApiError(
                404,
                f"no exemplar {exemplar_id!r} in library {library!r}",
                "pick one from the queue",
            ) from None

    def saved(e: ExemplarEntry) -> tuple[Annotation | None, str | None]:
        """The saved annotation and what is wrong with its file (one of them is None)."""
        try:
            return store.read(e.library, e.exemplar_id), None
        except AnnotationError as exc:
            return None, str(exc)

    def queue_state(a: Annotation | None, problem: str | None) -> str:
        return "broken" if problem else state_of(a)

    async def body_annotation(request: Request, e: ExemplarEntry) -> Annotation:
        raw = await request.body()
        kind = request.headers.get("content-type", "").split(";")[0].strip().lower()
        if kind != "application/json":
            raise ApiError(415, f"the body is {kind or 'untyped'}", "send application/json")
        try:
            obj = json.loads(raw)
        except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
            said = str(exc) if not isinstance(exc, RecursionError) else "nested too deeply"
            raise ApiError(422, f"the body is not JSON ({said})", "send a JSON object") from exc
        if isinstance(obj, dict):
            obj.setdefault("schema", SCHEMA_VERSION)
            obj.setdefault("exemplar_id", e.exemplar_id)
            obj.setdefault("library", e.library)
        try:
            annotation = parse_annotation(obj, f"annotation of {e.exemplar_id}")
        except AnnotationError as exc:
            raise ApiError(422, exc.problem, exc.fix) from exc
        if (annotation.library, annotation.exemplar_id) != (e.library, e.exemplar_id):
            raise ApiError(422, "the body names another exemplar", "save it at its own URL")
        return annotation

    @app.get("/api/libraries")
    def libraries() -> list[dict]:
        index.refresh()
        out = []
        for library in index.libraries():
            counts = dict.fromkeys(STATES, 0)
            for e in index.exemplars(library):
                counts[queue_state(*saved(e))] += 1
            out.append({"name": library, "total": sum(counts.values()), "counts": counts})
        return out

    @app.get("/api/libraries/{library}/exemplars")
    def exemplars(library: str) -> list[dict]:
        try:
            entries = index.exemplars(library)
        except KeyError:
            raise ApiError(404, f"no library {library!r}", "pick one from the list") from None
        rows = []
        for e in entries:
            a, problem = saved(e)
            rows.append(
                {
                    "id": e.exemplar_id,
                    "state": queue_state(a, problem),
                    "size_px": list(e.size_px),
                    "revision": 0 if a is None else a.revision,
                    "annotator": "" if a is None else a.annotator,
                    **({"problem": problem} if problem else {}),
                }
            )
        return rows

    @app.get("/api/libraries/{library}/exemplars/{exemplar_id}")
    def exemplar(library: str, exemplar_id: str) -> dict:
        e = entry(library, exemplar_id)
        found, problem = saved(e)
        a = found or Annotation(exemplar_id=e.exemplar_id, library=e.library)
        return {
            "id": e.exemplar_id,
            "library": e.library,
            "size_px": list(e.size_px),
            "state": queue_state(a if a.revision else None, problem),
            "annotation": a.to_json(),
            **({"problem": problem} if problem else {}),
        }

    @app.get("/api/libraries/{library}/exemplars/{exemplar_id}/images/{layer}.png")
    def image(library: str, exemplar_id: str, layer: str) -> Response:
        e = entry(library, exemplar_id)
        try:
            picture = exemplar_picture(e.folder, layer)
        except ValueError as exc:
            raise ApiError(404, str(exc), "ask for colour, mask or alpha") from exc
        except OSError as exc:
            raise ApiError(500, f"{e.folder}: {exc}", "re-run the mask stage") from exc
        return Response(png_bytes(picture), media_type="image/png")

    def propose(e: ExemplarEntry, annotation: Annotation | None) -> dict:
        try:
            return service.propose(e.folder, annotation)
        except InputError as exc:
            raise ApiError(422, exc.problem, exc.fix) from exc

    @app.get("/api/libraries/{library}/exemplars/{exemplar_id}/proposal")
    async def proposal(library: str, exemplar_id: str, request: Request) -> dict:
        return await solves.run(request, propose, entry(library, exemplar_id), None)

    @app.post("/api/libraries/{library}/exemplars/{exemplar_id}/spine")
    async def spine(library: str, exemplar_id: str, request: Request) -> dict:
        e = entry(library, exemplar_id)
        annotation = await body_annotation(request, e)
        return await solves.run(request, propose, e, annotation)

    @app.post("/api/libraries/{library}/exemplars/{exemplar_id}/uv")
    async def uv(library: str, exemplar_id: str, request: Request) -> Response:
        e = entry(library, exemplar_id)
        annotation = await body_annotation(request, e)
        return Response(await solves.run(request, uv_png, e, annotation), media_type="image/png")

    def uv_png(e: ExemplarEntry, annotation: Annotation) -> bytes:
        try:
            return png_bytes(service.uv_picture(e.folder, annotation))
        except InputError as exc:
            raise ApiError(422, exc.problem, exc.fix) from exc

    @app.put("/api/libraries/{library}/exemplars/{exemplar_id}/annotation")
    async def save(library: str, exemplar_id: str, request: Request) -> dict:
        e = entry(library, exemplar_id)
        annotation = await body_annotation(request, e)
        try:
            written = store.save(annotation)
        except StaleRevisionError as exc:
            current = exc.current.to_json() if exc.current is not None else None
            raise ApiError(
                409,
                str(exc),
                "reload to see the other save, or keep yours to save it over that one",
                current=current,
            ) from exc
        except AnnotationError as exc:
            # Locked, not a conflict: no save goes over a file nobody can read back.
            raise ApiError(423, str(exc), "fix or delete the file on disk, then save") from exc
        return {"annotation": written.to_json(), "state": state_of(written)}

    mount_pages(app, UI_DIR)
    return app


def serve(
    masks: Path, annotations: Path, params: dict, host: str, port: int, token: str | None
) -> int:
    """Run the annotation server until interrupted; 2 when it must not start.

    A bind to anything but loopback exposes the annotations to the network, so it needs
    a token (then every API call must carry it).
    """
    import sys

    refusal = bind_refusal(host, token, "PIPELINE_UI_TOKEN")
    if refusal is not None:
        print(refusal, file=sys.stderr)
        return 2
    if not Path(masks).is_dir():
        print(
            f"error: {masks}: no mask folder; run `dvc repro` (or `./run demo`) first",
            file=sys.stderr,
        )
        return 2
    Path(annotations).mkdir(parents=True, exist_ok=True)
    app = create_app(
        ExemplarIndex(masks),
        AnnotationStore(annotations),
        SpineService(params),
        token=token or None,
        loopback_only=is_loopback(host),
    )
    return run_server(app, host, port, token, "annotation UI")
