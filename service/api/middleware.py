"""ASGI middleware of the service: every error as problem+json, the Host allow-list of a
server without authentication, and the request body limits (size, JSON nesting, numbers).

Each answers by itself, before the routes: what it refuses never reaches a parser.
"""

from __future__ import annotations

import ipaddress
import json
from http import HTTPStatus
from typing import Any
from urllib.parse import urlsplit

from starlette.datastructures import Headers

from cem_service.api.bodies import JsonLimitError, check_json
from cem_service.api.problems import PROBLEM_JSON, Problem

__all__ = ["BodyGuard", "HostGuard", "ProblemGuard", "is_loopback"]

Scope = dict[str, Any]


def is_loopback(host: str) -> bool:
    """``localhost`` (and its subdomains, RFC 6761) or a loopback address."""
    host = host.lower().rstrip(".")
    if host == "localhost" or host.endswith(".localhost"):
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


async def _send_problem(scope: Scope, send: Any, problem: Problem) -> None:
    body = json.dumps(problem.body(scope.get("path", ""))).encode()
    headers = [
        (b"content-type", PROBLEM_JSON.encode()),
        (b"content-length", str(len(body)).encode()),
        *((k.lower().encode(), v.encode()) for k, v in problem.headers.items()),
    ]
    await send({"type": "http.response.start", "status": problem.status, "headers": headers})
    await send({"type": "http.response.body", "body": body})


class ProblemGuard:
    """Any 4xx/5xx answer that is not problem+json (Starlette's Range errors, the CORS
    preflight refusal, ...) is rewritten as one, its text as ``detail``, its headers kept."""

    def __init__(self, app: Any) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        start: dict[str, Any] | None = None
        chunks: list[bytes] = []

        async def guarded(message: dict[str, Any]) -> None:
            nonlocal start
            if message["type"] == "http.response.start":
                ctype = Headers(raw=message.get("headers", [])).get("content-type", "")
                if message["status"] >= 400 and not ctype.startswith(PROBLEM_JSON):
                    start = message
                    return
            elif message["type"] == "http.response.body" and start is not None:
                chunks.append(message.get("body", b""))
                if message.get("more_body"):
                    return
                status = start["status"]
                keep = {
                    k.decode(): v.decode()
                    for k, v in start.get("headers", [])
                    if k.lower() not in (b"content-type", b"content-length")
                }
                text = b"".join(chunks).decode(errors="replace").strip()[:500]
                try:
                    phrase = HTTPStatus(status).phrase
                except ValueError:
                    phrase = "Error"
                await _send_problem(
                    scope,
                    send,
                    Problem(status, "about:blank", phrase, text or phrase, headers=keep),
                )
                return
            await send(message)

        await self.app(scope, receive, guarded)


class HostGuard:
    """DNS-rebinding guard: a server without authentication answers only requests whose
    ``Host`` is a loopback name or address, or one of ``allowed`` (421 otherwise). With
    tokens every Host is served: a rebound page has no token."""

    def __init__(self, app: Any, allowed: tuple[str, ...]) -> None:
        self.app = app
        self.allowed = {h.lower().rstrip(".") for h in allowed}

    def _served(self, host_header: str) -> bool:
        try:
            host = urlsplit("//" + host_header).hostname
            _ = urlsplit("//" + host_header).port  # a malformed port raises
        except ValueError:
            return False
        return bool(host) and (is_loopback(host) or host.rstrip(".") in self.allowed)

    async def __call__(self, scope: Scope, receive: Any, send: Any) -> None:
        state = getattr(scope["app"].state, "cem", None) if "app" in scope else None
        if scope["type"] != "http" or state is None or state.auth_required:
            await self.app(scope, receive, send)
            return
        host = Headers(scope=scope).get("host", "")
        if self._served(host):
            await self.app(scope, receive, send)
            return
        await _send_problem(
            scope,
            send,
            Problem(
                421,
                "misdirected",
                "Host not served",
                f"Host {host[:100]!r} is not served: without authentication (CEM_AUTH=none) the "
                "server answers only loopback names and addresses and CEM_ALLOWED_HOSTS",
                errors=[{"field": "Host", "message": "not a loopback name or an allowed host"}],
            ),
        )


class BodyGuard:
    """Reads the body before the app does: over ``max_bytes`` is 413 (a declared
    ``Content-Length`` before reading); a JSON body nested deeper than ``max_depth`` or with
    a number token longer than ``max_number_chars`` is 422. The body is then replayed."""

    def __init__(self, app: Any, max_bytes: int, max_depth: int, max_number_chars: int) -> None:
        self.app = app
        self.max_bytes, self.max_depth, self.max_number_chars = (
            max_bytes,
            max_depth,
            max_number_chars,
        )

    def _too_large(self) -> Problem:
        return Problem(
            413,
            "too-large",
            "Request body too large",
            f"the body exceeds the server's max_body_bytes = {self.max_bytes}",
            headers={"Connection": "close"},
            limit="max_body_bytes",
            allowed=self.max_bytes,
        )

    async def __call__(self, scope: Scope, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = Headers(scope=scope)
        declared = headers.get("content-length", "")
        if declared.isdigit() and int(declared) > self.max_bytes:
            await _send_problem(scope, send, self._too_large())
            return
        chunks: list[bytes] = []
        size = 0
        while True:
            message = await receive()
            if message["type"] != "http.request":  # the client left
                return
            chunks.append(message.get("body", b""))
            size += len(chunks[-1])
            if size > self.max_bytes:
                await _send_problem(scope, send, self._too_large())
                return
            if not message.get("more_body"):
                break
        body = b"".join(chunks)
        media = headers.get("content-type", "").split(";")[0].strip().lower()
        if body and (media == "application/json" or media.endswith("+json")):
            try:
                check_json(body, self.max_depth, self.max_number_chars)
            except JsonLimitError as exc:
                await _send_problem(
                    scope,
                    send,
                    Problem(
                        422,
                        "invalid-input",
                        "Request body over a limit",
                        str(exc),
                        errors=exc.errors,
                        limit=exc.limit,
                        allowed=exc.allowed,
                        requested=exc.requested,
                    ),
                )
                return
        replayed = False

        async def replay() -> dict[str, Any]:
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": body, "more_body": False}
            return dict(await receive())

        await self.app(scope, replay, send)
