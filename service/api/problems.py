"""Errors as RFC 9457 problem objects (``application/problem+json``) with OGC type URIs.

Routes raise :class:`Problem`; the handlers installed by :func:`install` turn it, Starlette's
HTTP errors (404 route, 405) and FastAPI's request validation errors into problem documents
(400 for a query, path or header parameter, as OGC API - Common wants; 422 for the body).
Extra members (``errors``, ``limit`` ...) follow RFC 9457 §3.2. What answers outside the
handlers is rewritten by :class:`cem_service.api.middleware.ProblemGuard`.
"""

from __future__ import annotations

import logging
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match

__all__ = ["OGC", "PROBLEM_JSON", "Problem", "document_problems", "install", "problem_responses"]

log = logging.getLogger("cem_service.api")
PROBLEM_JSON = "application/problem+json"
PROBLEM_REF = "#/components/schemas/ProblemDoc"
_OGC_BASE = "http://www.opengis.net/def/exceptions/ogcapi-processes-1/1.0/"
OGC = {
    "no-such-process": _OGC_BASE + "no-such-process",
    "no-such-job": _OGC_BASE + "no-such-job",
    "result-not-ready": _OGC_BASE + "result-not-ready",
    "no-such-output": _OGC_BASE + "no-such-output",
    "invalid-parameter": "http://www.opengis.net/def/exceptions/ogcapi-common-1/1.0/"
    "invalid-parameter-value",
    "invalid-input": _OGC_BASE + "invalid-input",
    "quota": "urn:cem:problem:quota-exceeded",
    "too-many-jobs": "urn:cem:problem:too-many-active-jobs",
    "idempotency": "urn:cem:problem:idempotency-key-reused",
    "unauthorized": "urn:cem:problem:unauthorized",
    "too-large": "urn:cem:problem:request-too-large",
    "job-failed": "urn:cem:problem:job-failed",
    "results-removed": "urn:cem:problem:results-removed",
    "not-ready": "urn:cem:problem:service-not-ready",
    "misdirected": "urn:cem:problem:host-not-served",
    "internal": "urn:cem:problem:internal-error",
}
_PARAMETERS = ("query", "path", "header", "cookie")
_BY_STATUS = {
    401: "unauthorized",
    404: "no-such-job",
    413: "too-large",
    422: "invalid-parameter",
    400: "invalid-parameter",
}


class Problem(Exception):
    """An HTTP error to send as problem+json (raised in routes only)."""

    def __init__(
        self,
        status: int,
        kind: str,
        title: str,
        detail: str = "",
        headers: dict[str, str] | None = None,
        **extra: Any,
    ) -> None:
        super().__init__(detail or title)
        self.status, self.kind, self.title, self.detail = status, kind, title, detail
        self.headers = headers or {}
        self.extra = extra

    def body(self, instance: str) -> dict[str, Any]:
        doc = {
            "type": OGC.get(self.kind, self.kind),
            "title": self.title,
            "status": self.status,
            "detail": self.detail,
            "instance": instance,
        }
        return {**doc, **self.extra}


def _respond(request: Request, problem: Problem) -> JSONResponse:
    return JSONResponse(
        problem.body(request.url.path),
        status_code=problem.status,
        headers=problem.headers,
        media_type=PROBLEM_JSON,
    )


def _field(loc: tuple[Any, ...]) -> str:
    parts = [str(p) for p in loc if p != "body"]
    out = ""
    for p in parts:
        out += f"[{p}]" if p.isdigit() else (f".{p}" if out else p)
    return out or "body"


_METHODS = ("GET", "HEAD", "POST", "PUT", "PATCH", "DELETE")


def _allowed(request: Request) -> set[str]:
    """The methods some route serves at the request's path (asked of the routes themselves:
    FastAPI nests included routers, whose own ``methods`` say nothing)."""
    routes = request.app.router.routes
    return {
        m
        for m in _METHODS
        if any(r.matches({**request.scope, "method": m})[0] == Match.FULL for r in routes)
    }


def install(app: FastAPI) -> None:
    """Install the problem+json exception handlers on ``app``."""

    @app.exception_handler(Problem)
    async def _problem(request: Request, exc: Problem) -> JSONResponse:
        return _respond(request, exc)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        kind = _BY_STATUS.get(exc.status_code, "about:blank")
        if exc.status_code == 404:
            kind = "about:blank"  # an unknown path, not an unknown job
        title = {413: "Request body too large", 405: "Method not allowed"}.get(
            exc.status_code, str(exc.detail)
        )
        headers = dict(exc.headers or {})
        if exc.status_code == 405:  # every method of the path, not only the first route's
            headers["Allow"] = ", ".join(sorted(_allowed(request)))
        return _respond(
            request, Problem(exc.status_code, kind, title, str(exc.detail), headers=headers)
        )

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError) -> JSONResponse:
        errors = [
            {"field": _field(tuple(e.get("loc", ()))), "message": str(e.get("msg", ""))}
            for e in exc.errors()
        ]
        detail = "; ".join(f"{e['field']}: {e['message']}" for e in errors)
        if any(e.get("loc", ("body",))[0] in _PARAMETERS for e in exc.errors()):
            return _respond(
                request,
                Problem(400, "invalid-parameter", "Invalid parameter", detail, errors=errors),
            )
        return _respond(
            request, Problem(422, "invalid-input", "Invalid request", detail, errors=errors)
        )

    @app.exception_handler(Exception)
    async def _internal(request: Request, exc: Exception) -> JSONResponse:
        log.exception("unhandled error on %s", request.url.path)
        return _respond(
            request, Problem(500, "internal", "Internal server error", type(exc).__name__)
        )


def problem_responses(*codes: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI ``responses`` entries documenting problem+json errors for ``codes``."""
    text = {
        304: "Not modified",
        400: "Invalid parameter",
        401: "Missing or unknown bearer token",
        404: "Not found",
        409: "Conflict",
        410: "Gone",
        413: "Request body too large",
        422: "Invalid input, quota exceeded or key reused",
        429: "Too many active jobs",
        500: "Job failed",
        503: "Not ready",
        507: "The server's disk is full (the job failed as disk_full)",
    }
    out: dict[int | str, dict[str, Any]] = {}
    for c in codes:
        out[c] = {"description": text.get(c, "Error")}
        if c != 304:
            out[c]["content"] = {PROBLEM_JSON: {"schema": {"$ref": PROBLEM_REF}}}
    return out


def document_problems(doc: dict[str, Any]) -> None:
    """Make every 4xx/5xx of an OpenAPI document a problem+json. FastAPI's own 422 stands only
    where a body is validated; an invalid parameter is 400; every operation may answer 421
    (the Host allow-list of a server without authentication)."""
    from cem_service.api.schemas import ProblemDoc

    doc.setdefault("components", {}).setdefault("schemas", {})["ProblemDoc"] = (
        ProblemDoc.model_json_schema(ref_template="#/components/schemas/{model}")
    )
    for ops in doc.get("paths", {}).values():
        for op in ops.values():
            responses = op.setdefault("responses", {})
            fastapi_422 = responses.get("422", {}).get("description") == "Validation Error"
            if fastapi_422 and "requestBody" not in op:
                del responses["422"]
            if op.get("parameters"):
                responses.setdefault("400", {"description": "Invalid parameter"})
            responses.setdefault("421", {"description": "Host not served"})
            for code, resp in responses.items():
                if code[:1] in "45":
                    resp["content"] = {PROBLEM_JSON: {"schema": {"$ref": PROBLEM_REF}}}
