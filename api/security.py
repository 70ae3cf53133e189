"""Who may talk to the service, checked before any route runs.

- **Hosts** (DNS rebinding): only requests whose ``Host`` is one the service serves get through
  (``TrustedHostMiddleware``); see :func:`allowed_hosts`.
- **Cross-site writes**: a POST must carry ``Content-Type: application/json`` or an ``X-Requested-With``
  header (checked by :class:`api.strict_route.StrictJsonRoute`, after routing, so a wrong method is still a
  405). A browser sends neither on a plain cross-site form or ``fetch`` without asking the service first (a
  CORS preflight, which it does not grant), so another web page cannot submit or cancel jobs through a
  visitor's browser; PUT, PATCH and DELETE always need that preflight.
- **Token**: with a token configured (``--token-file`` / ``ETAMP_TOKEN``) every write needs it, as
  ``Authorization: Bearer <token>`` or the ``etamp_token`` cookie that ``POST /auth/login`` sets (for the
  dashboard, whose event streams and viewer cannot send headers); on a non-loopback address reads need it
  too. The health probes, the API docs, the login page and the dashboard's static files stay public.
"""

from __future__ import annotations

import json
import secrets
import socket
from http.cookies import SimpleCookie
from pathlib import Path
from typing import Any

from fastapi import APIRouter, Request, Response
from fastapi.responses import FileResponse, JSONResponse
from pydantic import BaseModel, ConfigDict, Field
from starlette.datastructures import Headers
from starlette.middleware.trustedhost import TrustedHostMiddleware
from starlette.types import ASGIApp, Receive, Scope, Send

from api.settings import Settings, is_loopback
from api.strict_route import StrictJsonRoute

COOKIE = "etamp_token"
WRITE_METHODS = frozenset({"POST", "PUT", "PATCH", "DELETE"})
# paths anyone may read: probes, docs, the login page and the dashboard's files (no job data in any)
PUBLIC_EXACT = frozenset(
    {
        "/",
        "/health",
        "/health/ready",
        "/docs",
        "/docs/oauth2-redirect",
        "/openapi.json",
        "/redoc",
        "/login",
        "/ui/config.json",
        "/ui/viewer.json",
        "/favicon.ico",
    }
)
PUBLIC_PREFIXES = ("/docs/assets/", "/ui/static/", "/ui/jobs/", "/viewer/", "/auth/")
LOGIN_PAGE = Path(__file__).resolve().parent / "static" / "login.html"


def allowed_hosts(settings: Settings) -> list[str]:
    """The ``Host`` names the service answers: ``--allowed-host`` if given, else the loopback names, plus
    the bound address and this machine's names and addresses when bound to a non-loopback address."""
    if settings.allowed_hosts:
        return list(settings.allowed_hosts)
    hosts = ["127.0.0.1", "localhost", "::1"]
    if not is_loopback(settings.host):
        hosts += [settings.host, socket.gethostname(), socket.getfqdn()]
        if settings.host in ("0.0.0.0", "::"):
            hosts += _local_addresses()
    return list(dict.fromkeys(h for h in hosts if h and h not in ("0.0.0.0", "::")))


def _local_addresses() -> list[str]:
    try:
        import psutil

        addrs = [
            a.address.split("%")[0]
            for nics in psutil.net_if_addrs().values()
            for a in nics
            if a.family in (socket.AF_INET, socket.AF_INET6)
        ]
    except Exception:  # no psutil or no permission: the names above still work
        return []
    return addrs


def _public(path: str) -> bool:
    return path in PUBLIC_EXACT or path.startswith(PUBLIC_PREFIXES)


class AccessGuard:
    """ASGI middleware: the cross-site rule for writes, then the token (see the module docstring)."""

    def __init__(self, app: ASGIApp, settings: Settings) -> None:
        self.app = app
        self.token = settings.api_token
        self.protect_reads = self.token is not None and not settings.loopback_only

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        method = scope["method"]
        path = scope["path"]
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope.get("headers", ())}
        write = method in WRITE_METHODS
        # the token this request must present (None: it needs none)
        token = self.token if (write or self.protect_reads) and not _public(path) else None
        if token is not None:
            given = _presented_token(headers)
            if given is None:
                await _send(
                    send,
                    401,
                    {
                        "detail": (
                            "this service needs its API token: send Authorization: Bearer <token> "
                            "(etamp submit: --token-file FILE or ETAMP_TOKEN; "
                            "the dashboard: log in at /login)"
                        )
                    },
                    {"www-authenticate": 'Bearer realm="etamp"'},
                )
                return
            if not secrets.compare_digest(given.encode(), token.encode()):
                await _send(
                    send,
                    401,
                    {"detail": "the API token is wrong: check --token-file / ETAMP_TOKEN"},
                    {"www-authenticate": 'Bearer realm="etamp", error="invalid_token"'},
                )
                return
        await self.app(scope, receive, send)


def _presented_token(headers: dict[str, str]) -> str | None:
    auth = headers.get("authorization", "")
    scheme, _, value = auth.partition(" ")
    if scheme.lower() == "bearer" and value.strip():
        return value.strip()
    cookie = SimpleCookie()
    try:
        cookie.load(headers.get("cookie", ""))
    except Exception:  # a malformed cookie header: as if none
        return None
    morsel = cookie.get(COOKIE)
    return morsel.value if morsel is not None and morsel.value else None


async def _send(
    send: Send, status: int, content: dict[str, Any], extra: dict[str, str] | None = None
) -> None:
    body = json.dumps(content).encode()
    headers = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]
    headers += [(k.encode(), v.encode()) for k, v in (extra or {}).items()]
    await send({"type": "http.response.start", "status": status, "headers": headers})
    await send({"type": "http.response.body", "body": body})


# -- the dashboard's login: the token in an HttpOnly, SameSite=Strict cookie --------------------------------

router = APIRouter(tags=["auth"], route_class=StrictJsonRoute)


class Login(BaseModel):
    model_config = ConfigDict(extra="forbid")
    token: str = Field(min_length=1, description="the service's API token")


@router.get("/login", include_in_schema=False)
def login_page() -> FileResponse:
    return FileResponse(LOGIN_PAGE, headers={"Cache-Control": "no-cache"})


@router.post(
    "/auth/login",
    status_code=204,
    summary="keep the API token in a cookie (for the dashboard)",
    responses={401: {"description": "wrong token"}},
)
def login(body: Login, request: Request) -> Response:
    token = request.app.state.settings.api_token
    if token is None:
        return Response(status_code=204)  # nothing to log in to
    if not secrets.compare_digest(body.token.encode(), token.encode()):
        return Response(
            json.dumps({"detail": "the API token is wrong"}), status_code=401, media_type="application/json"
        )
    response = Response(status_code=204)
    response.set_cookie(
        COOKIE,
        token,
        httponly=True,
        samesite="strict",
        path="/",
        secure=request.url.scheme == "https",
        max_age=30 * 24 * 3600,
    )
    return response


@router.post("/auth/logout", status_code=204, summary="forget the token cookie")
def logout() -> Response:
    response = Response(status_code=204)
    response.delete_cookie(COOKIE, path="/")
    return response


class HostGuard(TrustedHostMiddleware):
    """``TrustedHostMiddleware`` whose refusal says which host was refused and how to allow it (JSON)."""

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if not self.allow_any and scope["type"] in ("http", "websocket"):
            raw = Headers(scope=scope).get("host", "")
            host = _host_name(raw)
            if not any(host == p or (p.startswith("*") and host.endswith(p[1:])) for p in self.allowed_hosts):
                await JSONResponse(
                    {
                        "detail": (
                            f"this service does not serve the host {raw!r}; if that is its name, "
                            f"start it with --allowed-host {host or 'NAME'} (or ETAMP_ALLOWED_HOSTS)"
                        )
                    },
                    status_code=400,
                )(scope, receive, send)
                return
        # not TrustedHostMiddleware's own check: it cuts '[::1]:8000' at the first ':' and refuses IPv6
        await self.app(scope, receive, send)


def _host_name(header: str) -> str:
    """'example.org:8000' -> 'example.org'; '[::1]:8000' -> '::1'."""
    header = header.strip().lower()
    if header.startswith("["):
        return header[1:].partition("]")[0]
    return header.rpartition(":")[0] if header.count(":") == 1 else header
