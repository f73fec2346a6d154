"""A real HTTP server on 127.0.0.1 for the client's origin tests: it answers each request
with ``handle(httpx.Request) -> httpx.Response`` (for example ``FakeOGC.handle``) and
records the requests it received, headers included, so a test can tell which origin saw
which header. A free port, one daemon thread, shut down on ``close``."""

from __future__ import annotations

import threading
from collections.abc import Callable
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import httpx

Handle = Callable[[httpx.Request], httpx.Response]
HOP_BY_HOP = frozenset({"content-length", "transfer-encoding", "connection", "keep-alive"})


class LoopbackServer:
    def __init__(self, handle: Handle) -> None:
        self.requests: list[httpx.Request] = []
        self._handle = handle
        self._httpd = ThreadingHTTPServer(("127.0.0.1", 0), self._handler_class())
        self._httpd.daemon_threads = True
        self.url = f"http://127.0.0.1:{self._httpd.server_address[1]}"
        self._thread = threading.Thread(
            target=self._httpd.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True
        )
        self._thread.start()

    def close(self) -> None:
        self._httpd.shutdown()
        self._httpd.server_close()
        self._thread.join(timeout=10)

    def authorizations(self) -> list[str | None]:
        """The ``Authorization`` header of each request received, None where absent."""
        return [r.headers.get("authorization") for r in self.requests]

    def _answer(self, request: httpx.Request) -> httpx.Response:
        self.requests.append(request)
        response = self._handle(request)
        response.read()
        return response

    def _handler_class(self) -> type[BaseHTTPRequestHandler]:
        server = self

        class Handler(BaseHTTPRequestHandler):
            def _serve(self) -> None:
                body = self.rfile.read(int(self.headers.get("content-length") or 0))
                request = httpx.Request(
                    self.command,
                    server.url + self.path,
                    headers=list(self.headers.items()),
                    content=body,
                )
                response = server._answer(request)
                self.send_response(response.status_code)
                for name, value in response.headers.multi_items():
                    if name.lower() not in HOP_BY_HOP:
                        self.send_header(name, value)
                self.send_header("Content-Length", str(len(response.content)))
                self.end_headers()
                if self.command != "HEAD":
                    self.wfile.write(response.content)

            do_GET = do_POST = do_DELETE = do_HEAD = _serve  # noqa: N815 (http.server names)

            def log_message(self, format: str, *args: object) -> None:
                pass  # keep the test output clean

        return Handler
