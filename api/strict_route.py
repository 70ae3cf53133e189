"""``StrictJsonRoute``: the routes of a router read JSON bodies with :mod:`services.strict_json`.

FastAPI parses a JSON body with Python's ``json`` (NaN and Infinity accepted, a 5000-digit integer or deep
nesting reported as "There was an error parsing the body"). This route class parses the body first, with
the strict reader, and answers a 422 naming the place; FastAPI then reads the already parsed body.
"""

from __future__ import annotations

import email.message
from collections.abc import Callable, Coroutine
from typing import Any

from fastapi import Request, Response
from fastapi.responses import JSONResponse
from fastapi.routing import APIRoute

from api.errors import validation_response
from services.strict_json import JsonInputError, loads


def is_json(content_type: str | None) -> bool:
    if not content_type:
        return False
    message = email.message.Message()
    message["content-type"] = content_type
    subtype = message.get_content_subtype()
    return message.get_content_maintype() == "application" and (
        subtype == "json" or subtype.endswith("+json")
    )


def body_loc(exc: JsonInputError) -> list[Any]:
    """The error's place as pydantic names it: a task's fields sit under its family (body.task.custom...)."""
    path = list(exc.path)
    doc = exc.document
    if path[:1] == ["task"] and len(path) > 1 and isinstance(doc, dict):
        task = doc.get("task")
        family = task.get("family") if isinstance(task, dict) else None
        if isinstance(family, str) and path[1] != "family":
            path.insert(1, family)
    return ["body", *path]


CROSS_SITE_415 = "a POST without Content-Type: application/json or an X-Requested-With header"


class StrictJsonRoute(APIRoute):
    """Also the cross-site rule: a POST needs a JSON Content-Type or an X-Requested-With header (a browser
    sends neither cross-site without a CORS preflight,
    so another web page cannot make it submit or cancel)."""

    def __init__(self, path: str, endpoint: Callable[..., Any], **kwargs: Any) -> None:
        methods = {m.upper() for m in kwargs.get("methods") or ()}
        if "POST" in methods:
            responses = dict(kwargs.get("responses") or {})
            responses.setdefault(
                415,
                {
                    "description": CROSS_SITE_415,
                    "content": {
                        "application/json": {
                            "schema": {"type": "object", "properties": {"detail": {"type": "string"}}}
                        }
                    },
                },
            )
            kwargs["responses"] = responses
        super().__init__(path, endpoint, **kwargs)

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()

        async def strict_handler(request: Request) -> Response:
            content_type = request.headers.get("content-type")
            if request.method == "POST" and not (
                is_json(content_type) or request.headers.get("x-requested-with")
            ):
                return JSONResponse(
                    {
                        "detail": (
                            f"POST {request.url.path} needs Content-Type: application/json "
                            "(with a JSON body, {} if there is nothing to send) "
                            "or an X-Requested-With header; a plain form or text request is refused "
                            f"(got Content-Type {content_type or 'none'!r}; "
                            "another web site could make a browser send it)"
                        )
                    },
                    status_code=415,
                )
            if request.method in ("POST", "PUT", "PATCH") and is_json(content_type):
                body = await request.body()
                if body:
                    try:
                        parsed = loads(body)
                    except JsonInputError as exc:
                        return validation_response(
                            [{"loc": body_loc(exc), "msg": exc.message, "type": exc.kind}]
                        )
                    request._json = (
                        parsed  # Starlette's cache of the parsed body: FastAPI reads it from there
                    )
            return await handler(request)

        return strict_handler
