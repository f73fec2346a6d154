"""The web page: static files under ``/ui/``, the same page for a browser that asks an OGC
route for ``text/html`` (content negotiation on ``Accept``), and the example cases its form
offers. The page holds no data: it reads the JSON API with the caller's bearer token, so
serving it needs none."""

from __future__ import annotations

import re
from importlib import resources
from pathlib import Path
from typing import Any

from fastapi import APIRouter
from fastapi.staticfiles import StaticFiles
from starlette.datastructures import Headers, MutableHeaders

__all__ = ["UI_DIR", "HtmlPages", "mount", "prefers_html", "router"]

UI_DIR = Path(str(resources.files("cem_service") / "ui"))
# the page runs only its own scripts and talks only to this server
SECURITY_HEADERS = {
    "Content-Security-Policy": "default-src 'none'; script-src 'self'; style-src 'self'; "
    "img-src 'self' data:; connect-src 'self'; form-action 'self'; base-uri 'none'; "
    "frame-ancestors 'none'",
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
}
# the OGC routes that have an HTML rendering (the page draws them from their JSON)
HTML_ROUTES = re.compile(
    r"^/(|conformance|processes(/[^/]+)?|jobs(/[^/]+(/results|/members)?)?)/?$"
)

router = APIRouter(tags=["ui"])


@router.get("/examples")
def examples() -> dict[str, Any]:
    """The paper's example cases (``cem example --list``), for the page's submit form."""
    from cem_core.examples import example_case, example_title, list_examples

    return {
        "examples": [
            {"name": name, "title": example_title(name), "case": example_case(name)}
            for name in list_examples()
        ]
    }


def _q(params: list[str]) -> float:
    for p in params:
        name, _, value = p.strip().partition("=")
        if name.strip().lower() == "q":
            try:
                return float(value)
            except ValueError:
                return 0.0
    return 1.0


def prefers_html(accept: str) -> bool:
    """Whether ``Accept`` names ``text/html`` with a higher quality than JSON (a browser's
    navigation; ``*/*`` alone, as clients send, means JSON)."""
    html = json = 0.0
    for part in accept.split(","):
        media, *params = part.split(";")
        media = media.strip().lower()
        q = _q(params)
        if media in ("text/html", "application/xhtml+xml"):
            html = max(html, q)
        elif media in ("application/json", "application/problem+json"):
            json = max(json, q)
    return html > json


class HtmlPages:
    """A GET of an OGC route whose ``Accept`` prefers ``text/html`` gets the page (which
    then reads the route's JSON); every answer of those routes says ``Vary: Accept``."""

    def __init__(self, app: Any) -> None:
        self.app = app
        self.page = (UI_DIR / "index.html").read_bytes()

    async def __call__(self, scope: dict[str, Any], receive: Any, send: Any) -> None:
        if scope["type"] != "http" or not HTML_ROUTES.match(scope["path"]):
            await self.app(scope, receive, send)
            return
        if scope["method"] in ("GET", "HEAD") and prefers_html(
            Headers(scope=scope).get("accept", "")
        ):
            headers = [
                (b"content-type", b"text/html; charset=utf-8"),
                (b"content-length", str(len(self.page)).encode()),
                (b"vary", b"Accept"),
                (b"cache-control", b"no-cache"),
                *((k.lower().encode(), v.encode()) for k, v in SECURITY_HEADERS.items()),
            ]
            await send({"type": "http.response.start", "status": 200, "headers": headers})
            body = b"" if scope["method"] == "HEAD" else self.page
            await send({"type": "http.response.body", "body": body})
            return

        async def vary(message: dict[str, Any]) -> None:
            if message["type"] == "http.response.start":
                MutableHeaders(scope=message).append("Vary", "Accept")
            await send(message)

        await self.app(scope, receive, vary)


class _UiFiles(StaticFiles):
    """The page's files, with the security headers and revalidation on every load."""

    async def get_response(self, path: str, scope: dict[str, Any]) -> Any:
        response = await super().get_response(path, scope)
        response.headers.update({**SECURITY_HEADERS, "Cache-Control": "no-cache"})
        return response


def mount(app: Any) -> None:
    """Serve ``/ui/`` (``/ui`` redirects there)."""
    app.mount("/ui", _UiFiles(directory=UI_DIR, html=True), name="ui")
