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
  422 when the body breaks the schema, 413 over 1 MB;
- ``/api/pen...``: the pen page's recordings (:func:`add_pen_routes`), page at ``/pen/``.

Hardening (:mod:`pipeline.web`): exemplars are looked up in the index by name (no path is
built from a request), bodies are capped, responses carry a Content-Security-Policy,
loopback binds accept only loopback host names (DNS rebinding), and with a token every
``/api`` call needs ``Authorization: Bearer <token>``.
"""

from __future__ import annotations

import threading
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from fastapi import FastAPI, Request
from fastapi.responses import Response
from starlette.concurrency import run_in_threadpool

from pipeline.annotation.index import STATES, ExemplarEntry, ExemplarIndex, state_of
from pipeline.annotation.pen_store import PenStore
from pipeline.annotation.spine_service import SpineService, exemplar_picture
from pipeline.annotation.store import AnnotationStore, StaleRevisionError
from pipeline.errors import InputError
from pipeline.formats.annotation import (
    SCHEMA_VERSION,
    Annotation,
    AnnotationError,
    parse_annotation,
)
from pipeline.formats.pen import SCHEMA_VERSION as PEN_SCHEMA
from pipeline.formats.pen import Recording, RecordingError, parse_recording
from pipeline.png import png_bytes
from pipeline.web import (
    ApiError,
    bind_refusal,
    harden,
    is_loopback,
    json_body,
    mount_pages,
    run_server,
)

UI_DIR = Path(__file__).resolve().parents[2] / "annotation_ui"

PEN_BODY_BYTES = 32 << 20
"""A pen page's save may be this large (a page of a few hundred strokes at 140 Hz with pose
is a few MB of JSON); every other body stays under the servers' 1 MB."""
FRESH_SURFACE = (1200.0, 700.0)
"""A new pen page's drawing area, px (the page's canvas; a save records its own)."""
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
    pens: PenStore | None = None,
    token: str | None = None,
    loopback_only: bool = True,
) -> FastAPI:
    """The annotation web app (API under ``/api``, the front end at ``/``)."""
    app = FastAPI(title="exemplar annotation", docs_url=None, redoc_url=None, openapi_url=None)
    harden(app, token, loopback_only, "annotation page itself", {"/api/pen/": PEN_BODY_BYTES})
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
        obj = await json_body(request)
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

    if pens is not None:
        add_pen_routes(app, pens)
    mount_pages(app, UI_DIR)
    return app


def add_pen_routes(app: FastAPI, pens: PenStore) -> None:
    """The pen page's API (HelpingHand capture, §2.3; docs/annotation.md):

    - ``GET /api/pen``: the saved pages (artist, page, revision, strokes);
    - ``GET /api/pen/{artist}/{page}``: one page (a fresh one at revision 0 when none);
    - ``PUT /api/pen/{artist}/{page}``: save; 200 with the saved page, 409 with the current
      one when the body's ``revision`` is stale, 422 when it breaks the format.
    """

    def names(artist: str, page: str) -> None:
        try:
            pens.path(artist, page)
        except RecordingError as exc:
            raise ApiError(404, exc.problem, exc.fix) from None

    @app.get("/api/pen")
    def pen_pages() -> list[dict]:
        return pens.pages()

    @app.get("/api/pen/{artist}/{page}")
    def pen_page(artist: str, page: str) -> dict:
        names(artist, page)
        try:
            found = pens.read(artist, page)
        except RecordingError as exc:
            raise ApiError(423, str(exc), "fix or delete the file on disk") from exc
        if found is None:
            found = Recording(artist, page, "", "browser", FRESH_SURFACE, ())
        return found.to_json()

    @app.put("/api/pen/{artist}/{page}")
    async def pen_save(artist: str, page: str, request: Request) -> dict:
        names(artist, page)
        obj = await json_body(request)
        obj.setdefault("schema", PEN_SCHEMA)
        if (obj.get("artist"), obj.get("page")) != (artist, page):
            raise ApiError(422, "the body names another page", "save it at its own URL")
        if obj.get("source") != "browser":
            raise ApiError(422, "a page saved here is drawn in the browser", "send source browser")
        try:
            recording = parse_recording(obj, f"pen page {artist}/{page}")
        except RecordingError as exc:
            raise ApiError(422, exc.problem, exc.fix) from exc
        try:
            written = await run_in_threadpool(pens.save, recording)
        except StaleRevisionError as exc:
            current = exc.current.to_json() if exc.current is not None else None
            raise ApiError(
                409, str(exc), "reload to see the other save, or keep yours", current=current
            ) from exc
        except RecordingError as exc:
            raise ApiError(423, str(exc), "fix or delete the file on disk, then save") from exc
        return written.to_json()


def serve(
    masks: Path,
    annotations: Path,
    params_of: Callable[[str], dict],
    host: str,
    port: int,
    token: str | None,
    pen: Path = Path("raw/pen"),
) -> int:
    """Run the annotation server until interrupted; 2 when it must not start.

    ``params_of(library)``: the vectorize values the spine proposals of that library's
    exemplars use. A bind to anything but loopback exposes the annotations to the network,
    so it needs a token (then every API call must carry it).
    """
    import sys

    refusal = bind_refusal(host, token, "PIPELINE_UI_TOKEN")
    if refusal is not None:
        print(refusal, file=sys.stderr)
        return 2
    if not Path(masks).is_dir():
        # The pen page needs no exemplars: an artist may record before anything is built.
        print(
            f"note: {masks}: no mask folder yet, so no exemplars to annotate (run `dvc repro` "
            "or `./run demo`); the pen page /pen/ works",
            file=sys.stderr,
        )
    try:
        Path(annotations).mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        fix = "give --annotations a folder"
        raise InputError(annotations, "is a file, not a folder", fix) from None
    except PermissionError:
        fix = "choose a writable folder"
        raise InputError(annotations, "cannot be created here", fix) from None
    app = create_app(
        ExemplarIndex(masks),
        AnnotationStore(annotations),
        SpineService(params_of),
        pens=PenStore(pen),
        token=token or None,
        loopback_only=is_loopback(host),
    )
    return run_server(app, host, port, token, "annotation UI")
