"""Error responses: validation problems as 422 naming each field, oversized bodies as 413 before
parsing, and any unexpected error as a JSON 500 carrying an id that is also in the log."""

from __future__ import annotations

import json
import logging
import re
import uuid
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from starlette.exceptions import HTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from services.strict_json import describe

log = logging.getLogger(__name__)

# errors whose input is the enclosing object (a missing field, a task without a known family): not quoted
_UNQUOTED = frozenset({"missing", "union_tag_not_found", "union_tag_invalid", "model_attributes_type"})


def field_errors(errors: Any, *, content_type: str = "application/json") -> list[dict[str, Any]]:
    """Pydantic/FastAPI errors reduced to loc, msg, type; each message quotes the value sent, shortened
    (never the whole input: it may be 1 MiB)."""
    out = []
    for err in errors:
        loc = [p if isinstance(p, int) else str(p) for p in err.get("loc", ())]
        kind = str(err.get("type", "value_error"))
        msg = str(err.get("msg", "invalid value"))
        if kind == "json_invalid":
            position = loc[1] if len(loc) > 1 else "?"
            cause = (err.get("ctx") or {}).get("error")
            msg = f"malformed JSON at character {position}" + (f": {cause}" if cause else "")
            loc = ["body"]
        elif loc == ["body"] and kind == "model_attributes_type" and "json" not in content_type:
            msg = (
                "the body must be a JSON object sent with Content-Type: application/json "
                f"(got {content_type or 'none'!r})"
            )
        elif loc == ["body"] and kind == "model_attributes_type":
            msg = 'the body must be a JSON object (a job: {"task": {"family": ...}, ...})'
        elif kind not in _UNQUOTED and "input" in err:
            msg = f"{msg}, got {describe(err['input'])}"
        out.append({"loc": loc, "msg": msg, "type": kind})
    return out


def summary(errors: list[dict[str, Any]]) -> str:
    parts = []
    for err in errors:
        loc = ".".join(str(p) for p in err["loc"]) or "request"
        parts.append(f"{loc}: {err['msg']}")
    return "; ".join(parts)


def validation_response(errors: list[dict[str, Any]]) -> JSONResponse:
    return JSONResponse(status_code=422, content={"detail": errors, "message": summary(errors)})


async def _on_validation_error(request: Request, exc: RequestValidationError) -> JSONResponse:
    content_type = request.headers.get("content-type", "")
    return validation_response(field_errors(exc.errors(), content_type=content_type))


async def _on_unexpected(request: Request, exc: Exception) -> JSONResponse:
    error_id = uuid.uuid4().hex[:12]
    log.error("error %s in %s %s", error_id, request.method, request.url.path, exc_info=exc)
    return JSONResponse(
        status_code=500,
        content={
            "detail": f"internal error {error_id}; the service log has the details",
            "error_id": error_id,
        },
    )


async def _on_http_error(request: Request, exc: HTTPException) -> Response:
    if exc.status_code == 400 and request.method in ("POST", "PUT", "PATCH"):
        # FastAPI's "There was an error parsing the body": bytes that are not text (e.g. not UTF-8)
        return validation_response(
            [
                {
                    "loc": ["body"],
                    "msg": "the body could not be read as JSON text (send UTF-8 JSON)",
                    "type": "json_invalid",
                }
            ]
        )
    if exc.status_code == 405:
        # Starlette names only the first route of the path in Allow; name the methods of all of them
        allowed = sorted(_allowed_methods(request))
        return JSONResponse(
            {"detail": f"method {request.method} not allowed here; use {', '.join(allowed)}"},
            status_code=405,
            headers={"Allow": ", ".join(allowed)},
        )
    return await http_exception_handler(request, exc)


def _allowed_methods(request: Request) -> set[str]:
    """The methods the OpenAPI document lists for the request's path (the public truth about the API)."""
    methods: set[str] = set()
    for template, operations in request.app.openapi().get("paths", {}).items():
        pattern = "^" + re.sub(r"\\\{[^/]+?\\\}", "[^/]+", re.escape(template)) + "$"
        if re.match(pattern, request.url.path):
            methods |= {m.upper() for m in operations if m in _VERBS}
    return methods


_VERBS = frozenset({"get", "put", "post", "delete", "options", "head", "patch", "trace"})


def install(app: FastAPI) -> None:
    # FastAPI's decorator form: Starlette's add_exception_handler is typed for handlers of any Exception
    app.exception_handler(RequestValidationError)(_on_validation_error)
    app.exception_handler(HTTPException)(_on_http_error)
    app.add_exception_handler(Exception, _on_unexpected)


class BodyTooLarge(HTTPException):
    def __init__(self, limit: int, size: int | None = None) -> None:
        got = f"{size} bytes" if size is not None else f"over {limit} bytes"
        super().__init__(
            413, f"request body too large: {got}; the limit is {limit} bytes (make the scene smaller)"
        )


class BodyLimit:
    """Reject request bodies over ``limit`` bytes with a JSON 413: at once from Content-Length, or while
    reading a chunked body (then raised as an HTTPException inside the app, which the app turns into 413)."""

    def __init__(self, app: ASGIApp, limit: int) -> None:
        self.app = app
        self.limit = limit

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        length = None
        for name, value in scope.get("headers", ()):
            if name == b"content-length":
                try:
                    length = int(value)
                except ValueError:
                    await _send_json(send, 400, {"detail": "invalid Content-Length header"})
                    return
        if length is not None and length > self.limit:
            await _send_json(send, 413, {"detail": BodyTooLarge(self.limit, length).detail})
            return
        seen = 0

        async def limited() -> Message:
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > self.limit:
                    raise BodyTooLarge(self.limit)
            return message

        await self.app(scope, limited, send)


async def _send_json(send: Send, status: int, content: dict[str, Any]) -> None:
    body = json.dumps(content).encode()
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [
                (b"content-type", b"application/json"),
                (b"content-length", str(len(body)).encode()),
                (b"connection", b"close"),
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})
