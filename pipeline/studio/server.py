"""The painting studio's web server: libraries, paintings and their strokes (docs/studio.md).

API (JSON unless said otherwise; every error is ``{"error": ..., "fix": ...}``):

- ``GET /api/libraries``: the newest release of every library (name, version, kind,
  manifest sha256);
- ``GET /api/paintings``; ``POST /api/paintings`` ``{name, canvas: [w, h], paper}``
  creates one (409 if the name is taken);
- ``GET /api/paintings/{name}``: the painting (its stroke log);
- ``GET /api/paintings/{name}/canvas.png``: the canvas at full resolution, the bytes
  ``render --painting`` writes;
- ``POST /api/paintings/{name}/strokes`` ``{stroke}``: lays the stroke and saves; answers
  the changed window as a PNG, with ``X-Window: x0,y0,x1,y1`` and ``X-Revision``;
- ``POST /api/paintings/{name}/refine`` ``{refinement: {mode: add | erase, points,
  width}}``: re-synthesises the last stroke, a decorative one, inside the scribble
  (§4.5.5); answers as a stroke does;
- ``POST /api/paintings/{name}/undo`` and ``/redo``: the window it changed as a PNG, with
  ``X-Window``, ``X-Revision`` and ``X-Strokes`` (the strokes in the log after it);
- ``POST /api/study/{library}/trials``: a new real-or-synthetic trial (§3.8,
  :mod:`pipeline.studio.study`): ``{id, library, version, left, right}`` (picture URLs);
  ``GET /api/study/trials/{id}/{left|right}.png``; ``POST /api/study/trials/{id}/answer``
  ``{pick, observer}`` records the pick (once; 409 after).

Hardening as the annotation server's (:mod:`pipeline.web`); a painting is found by name
in the paintings folder, a library by name in the releases folder.
"""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.responses import Response
from starlette.concurrency import run_in_threadpool

from pipeline.library.reader import LibraryError
from pipeline.png import png_bytes
from pipeline.runtime.painting import PaintingError
from pipeline.studio.store import NotFound, OpenPainting, Studio
from pipeline.studio.study import SIDES, Study, StudyError
from pipeline.web import (
    ApiError,
    bind_refusal,
    harden,
    is_loopback,
    json_body,
    mount_pages,
    run_server,
)

UI_DIR = Path(__file__).resolve().parents[2] / "studio_ui"


def _png(opened: OpenPainting, window: tuple[int, int, int, int] | None = None) -> bytes:
    """The canvas, or its ``(x0, y0, x1, y1)`` window, as PNG bytes."""
    return png_bytes(opened.canvas.srgb8(window))


async def _window_png(opened: OpenPainting, window: tuple[int, int, int, int] | None) -> Response:
    """What a change may have changed (None: the whole canvas) as a PNG, with where it goes
    (``X-Window``), the painting's revision and its strokes after it."""
    window = opened.full if window is None else window
    png = await run_in_threadpool(_png, opened, window)
    headers = {
        "X-Window": ",".join(map(str, window)),
        "X-Revision": str(opened.painting.revision),
        "X-Strokes": str(len(opened.painting.strokes)),
    }
    return Response(png, media_type="image/png", headers=headers)


def create_app(
    studio: Studio,
    *,
    study: Study | None = None,
    token: str | None = None,
    loopback_only: bool = True,
) -> FastAPI:
    """The studio web app (API under ``/api``, the page at ``/``, the study at ``/study/``)."""
    app = FastAPI(title="painting studio", docs_url=None, redoc_url=None, openapi_url=None)
    harden(app, token, loopback_only, "studio page itself")

    async def work(func, *args):
        """``func(*args)`` in a worker thread; a bad painting or library is one 4xx."""
        try:
            return await run_in_threadpool(func, *args)
        except NotFound as exc:
            raise ApiError(404, str(exc), "pick one from the list") from exc
        except (PaintingError, LibraryError) as exc:
            raise ApiError(422, str(exc), "the painting is left as it was") from exc

    @app.get("/api/libraries")
    async def libraries() -> list[dict]:
        out = []
        for library in await work(studio.released):
            entry = {
                "name": library.name,
                "version": library.version,
                "kind": library.kind,
                "manifest_sha256": library.manifest["manifest_sha256"],
            }
            out.append(entry)
        return out

    @app.get("/api/paintings")
    def paintings() -> list[str]:
        return studio.names()

    @app.post("/api/paintings")
    async def create(request: Request) -> dict:
        body = await json_body(request)
        name, canvas, paper = body.get("name"), body.get("canvas"), body.get("paper", "#fbfaf6")
        if not isinstance(name, str) or not isinstance(canvas, list) or len(canvas) != 2:
            raise ApiError(422, "a new painting needs a name and canvas [w, h]", "send both")
        try:
            painting = await work(studio.create, name, *canvas, paper)
        except FileExistsError:
            fix = "open it, or pick a new name"
            raise ApiError(409, f"a painting {name!r} exists", fix) from None
        return painting.to_json()

    @app.get("/api/paintings/{name}")
    async def painting(name: str) -> Response:
        return Response(await work(studio.document, name), media_type="application/json")

    @app.get("/api/paintings/{name}/canvas.png")
    async def canvas(name: str) -> Response:
        opened = await work(studio.open, name)
        return Response(await run_in_threadpool(_png, opened), media_type="image/png")

    async def member(request: Request, key: str) -> dict:
        """The JSON object a request's body holds under ``key``, or a 422."""
        body = await json_body(request)
        if not isinstance(body.get(key), dict):
            raise ApiError(422, f"the body needs a {key}", f"send {{{key}: {{...}}}}")
        return body[key]

    @app.post("/api/paintings/{name}/strokes")
    async def stroke(name: str, request: Request) -> Response:
        stroke = await member(request, "stroke")
        return await _window_png(*await work(studio.add_stroke, name, stroke))

    @app.post("/api/paintings/{name}/refine")
    async def refine(name: str, request: Request) -> Response:
        refinement = await member(request, "refinement")
        return await _window_png(*await work(studio.refine, name, refinement))

    @app.post("/api/paintings/{name}/{action}")
    async def history(name: str, action: str) -> Response:
        if action not in ("undo", "redo"):
            raise ApiError(404, f"no action {action!r}", "undo or redo")
        return await _window_png(*await work(getattr(studio, action), name))

    if study is not None:
        add_study_routes(app, studio, study, work)
    mount_pages(app, UI_DIR)
    return app


def add_study_routes(app: FastAPI, studio: Studio, study: Study, work) -> None:
    """The real-or-synthetic study's API (module docstring)."""

    @app.post("/api/study/{library}/trials")
    async def new_trial(library: str) -> dict:
        released = await work(studio.latest, library)
        try:
            trial = await work(study.trial, released)
        except StudyError as exc:
            raise ApiError(422, str(exc), "pick a stroke library") from exc
        pictures = {side: f"/api/study/trials/{trial.id}/{side}.png" for side in SIDES}
        return {"id": trial.id, "library": released.name, "version": released.version, **pictures}

    @app.get("/api/study/trials/{trial_id}/{side}.png")
    def trial_picture(trial_id: str, side: str) -> Response:
        try:
            return Response(study.picture(trial_id, side), media_type="image/png")
        except StudyError as exc:
            raise ApiError(404, str(exc), "start a new trial") from exc

    @app.post("/api/study/trials/{trial_id}/answer")
    async def answer(trial_id: str, request: Request) -> dict:
        body = await json_body(request)
        try:
            await run_in_threadpool(study.answer, trial_id, body.get("pick"), body.get("observer"))
        except StudyError as exc:
            status = 409 if "no open trial" in str(exc) else 422
            raise ApiError(status, str(exc), "start a new trial") from exc
        return {"recorded": True}


def serve(
    paintings: Path,
    libraries: Path,
    host: str,
    port: int,
    token: str | None,
    study: Path = Path("processed/study"),
) -> int:
    """Run the studio until interrupted; 2 when it must not start."""
    import sys

    refusal = bind_refusal(host, token, "PIPELINE_UI_TOKEN")
    if refusal is not None:
        print(refusal, file=sys.stderr)
        return 2
    if not Path(libraries).is_dir():
        print(
            f"error: {libraries}: no released libraries; run ./run demo (or dvc repro) first",
            file=sys.stderr,
        )
        return 2
    app = create_app(
        Studio(paintings, libraries),
        study=Study(study),
        token=token or None,
        loopback_only=is_loopback(host),
    )
    return run_server(app, host, port, token, "studio")
