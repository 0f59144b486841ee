"""What both web servers (annotation, studio) do to every request: the hardening.

Bodies are capped (413), responses carry a Content-Security-Policy, requests that write or
compute must come from the page itself (403), loopback binds accept only loopback host
names (DNS rebinding), and with a token every ``/api`` call needs ``Authorization: Bearer
<token>`` (401). Errors are ``{"error": ..., "fix": ...}`` (:class:`ApiError`). A bind off
loopback needs a token (:func:`bind_refusal`).
"""

from __future__ import annotations

import hmac
import ipaddress
import json
from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from starlette.middleware.trustedhost import TrustedHostMiddleware

COMMON_UI_DIR = Path(__file__).resolve().parents[1] / "ui_common"
"""What both pages share (the API client), served at ``/common/``."""
MAX_BODY_BYTES = 1 << 20
"""Request bodies above 1 MB are refused (HTTP 413)."""
LOOPBACK_HOSTS = ["127.0.0.1", "localhost", "::1", "[::1]"]
CSP = (
    "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' blob:; "
    "connect-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'"
)
SAFE_METHODS = ("GET", "HEAD", "OPTIONS")


def is_loopback(host: str) -> bool:
    """True for ``localhost`` and loopback addresses (``127.0.0.0/8``, ``::1``).

    >>> is_loopback("127.0.0.2"), is_loopback("[::1]"), is_loopback("0.0.0.0")
    (True, True, False)
    """
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def bind_refusal(host: str, token: str | None, variable: str) -> str | None:
    """The ``error:`` line for a bind that exposes the server without a token, else None."""
    if is_loopback(host) or token:
        return None
    return (
        f"error: binding {host} (not loopback) needs a token; "
        f"pass --token T (or set {variable}), or bind 127.0.0.1"
    )


def run_server(app: FastAPI, host: str, port: int, token: str | None, title: str) -> int:
    """Print the page's URL (with the token, which the page keeps) and serve ``app`` with
    uvicorn until interrupted."""
    import sys

    import uvicorn

    shown = f"[{host}]" if ":" in host else host
    secret = f"#token={token}" if token else ""
    print(f"{title}: http://{shown}:{port}/{secret}", file=sys.stderr, flush=True)
    uvicorn.run(app, host=host, port=port, log_level="warning", access_log=False)
    return 0


class ApiError(Exception):
    """An error answered as ``{"error", "fix"}`` with an HTTP status."""

    def __init__(self, status: int, error: str, fix: str = "", **extra):
        self.status, self.error, self.fix, self.extra = status, error, fix, extra
        super().__init__(error)


async def json_body(request: Request) -> dict:
    """The request's JSON object, or an ApiError: 415 for another content type, 422 for a
    body that is not JSON or not an object."""
    kind = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if kind != "application/json":
        raise ApiError(415, f"the body is {kind or 'untyped'}", "send application/json")
    try:
        obj = json.loads(await request.body())
    except (ValueError, RecursionError) as exc:
        said = "nested too deeply" if isinstance(exc, RecursionError) else str(exc)
        raise ApiError(422, f"the body is not JSON ({said})", "send a JSON object") from exc
    if not isinstance(obj, dict):
        raise ApiError(422, "the body is not a JSON object", "send a JSON object")
    return obj


def error_response(status: int, error: str, fix: str = "", **extra) -> JSONResponse:
    return JSONResponse({"error": error, "fix": fix, **extra}, status_code=status)


def mount_pages(app: FastAPI, folder: Path) -> None:
    """Serve a page's folder at ``/`` and the shared scripts at ``/common/`` (last: the
    API routes come first)."""
    if COMMON_UI_DIR.is_dir():
        app.mount("/common", StaticFiles(directory=COMMON_UI_DIR), name="common")
    if folder.is_dir():
        app.mount("/", StaticFiles(directory=folder, html=True), name="ui")


def harden(
    app: FastAPI,
    token: str | None,
    loopback_only: bool,
    page: str,
    larger: dict[str, int] | None = None,
) -> None:
    """Install the hardening on ``app``; ``page`` names the page a refusal points to;
    ``larger`` raises the body limit for paths under some prefixes (a pen page's save)."""

    @app.exception_handler(ApiError)
    async def api_error(_request: Request, exc: ApiError):
        return error_response(exc.status, exc.error, exc.fix, **exc.extra)

    @app.middleware("http")
    async def guard(request: Request, call_next):
        if request.method not in SAFE_METHODS and not _same_origin(request):
            # A page of another site may make a browser send a request here (text/plain
            # needs no preflight): every request that writes or computes is refused.
            return secure(error_response(403, "a request from another site", f"use the {page}"))
        if token is not None and request.url.path.startswith("/api"):
            given = request.headers.get("authorization", "")
            if not hmac.compare_digest(given.encode(), f"Bearer {token}".encode()):
                response = error_response(
                    401, "this server needs a token", "open the URL the server printed"
                )
                response.headers["WWW-Authenticate"] = "Bearer"
                return secure(response)
        return secure(await call_next(request))

    if loopback_only:
        app.add_middleware(TrustedHostMiddleware, allowed_hosts=LOOPBACK_HOSTS)
    app.add_middleware(BodyLimit, larger=larger or {})


class BodyLimit:
    """ASGI middleware: refuse bodies over ``limit`` bytes (declared or streamed) with 413;
    ``larger`` maps path prefixes to their own limit."""

    def __init__(self, app, limit: int = MAX_BODY_BYTES, larger: dict[str, int] | None = None):
        self.app, self.limit, self.larger = app, limit, larger or {}

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        path = scope.get("path", "")
        limit = next((v for k, v in self.larger.items() if path.startswith(k)), self.limit)
        declared = dict(scope.get("headers") or []).get(b"content-length")
        too_big = secure(
            error_response(413, f"the request body is over {limit} bytes", "send less")
        )
        if declared is not None and (not declared.isdigit() or int(declared) > limit):
            return await too_big(scope, receive, send)
        if declared is not None:
            return await self.app(scope, receive, send)
        # A streamed (chunked) body: read it up to the limit before the app sees any of it.
        chunks, size, more = [], 0, True
        while more:
            message = await receive()
            if message["type"] != "http.request":
                return await self.app(scope, receive, send)  # the client went away
            chunks.append(message.get("body", b""))
            size += len(chunks[-1])
            more = message.get("more_body", False)
            if size > limit:
                return await too_big(scope, receive, send)
        replayed = False

        async def replay():
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": b"".join(chunks), "more_body": False}
            return await receive()

        return await self.app(scope, replay, send)


def _same_origin(request: Request) -> bool:
    """No browser says the request comes from another site: ``Sec-Fetch-Site`` is absent,
    ``same-origin`` or ``none``, and ``Origin`` is absent or this server's own."""
    site = request.headers.get("sec-fetch-site")
    if site is not None and site not in ("same-origin", "none"):
        return False
    origin = request.headers.get("origin")
    if origin is None:
        return True
    own = f"{request.url.scheme}://{request.headers.get('host', '')}"
    return origin.rstrip("/").lower() == own.lower()


def secure(response: Response) -> Response:
    """``response`` with the security headers every answer carries."""
    response.headers["Content-Security-Policy"] = CSP
    response.headers["X-Content-Type-Options"] = "nosniff"
    response.headers["Referrer-Policy"] = "no-referrer"
    response.headers["Cache-Control"] = "no-store"
    return response
