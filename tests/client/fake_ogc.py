"""An in-memory OGC API – Processes server for the client's unit tests, served through
``httpx.MockTransport`` (which works for both the sync and the async client).

Each job follows a *script* of ``(status, progress)`` states; every ``GET /jobs/{id}``
advances one state (so ``wait`` sees progress), and identical consecutive states share an
ETag (so ``If-None-Match`` yields 304). Faults are injected by pushing responses onto
``fake.faults``: a queued ``httpx.Response`` or exception is returned/raised by the next
request whose path starts with the key (or equals it, if the key ends with ``$``).

A plain module (not ``conftest``) with a name no other test directory uses, so that the
tests can import it.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import httpx

BASE = "http://cem.test"
PROBLEM = "application/problem+json"
OGC_EXC = "http://www.opengis.net/def/exceptions/ogcapi-processes-1/1.0"
DEFAULT_SCRIPT = [
    ("accepted", 0),
    ("running", 0),
    ("running", 0),
    ("running", 60),
    ("successful", 100),
]


def problem(
    status: int,
    title: str,
    type_: str = "about:blank",
    headers: dict[str, str] | None = None,
    **extra: Any,
) -> httpx.Response:
    doc = {"type": type_, "title": title, "status": status, **extra}
    headers = {"content-type": PROBLEM, **(headers or {})}
    return httpx.Response(status, content=json.dumps(doc), headers=headers)


class BrokenStream(httpx.SyncByteStream, httpx.AsyncByteStream):
    """Yields ``data`` in chunks, then drops the connection (a ReadError) if ``cut``."""

    def __init__(self, data: bytes, cut: bool) -> None:
        self.data, self.cut = data, cut

    def _chunks(self) -> Iterator[bytes]:
        for i in range(0, len(self.data), 1000):
            yield self.data[i : i + 1000]
        if self.cut:
            raise httpx.ReadError("connection reset by peer")

    def __iter__(self) -> Iterator[bytes]:
        yield from self._chunks()

    async def __aiter__(self):  # type: ignore[override]
        for chunk in self._chunks():
            yield chunk


@dataclass
class FakeJob:
    id: str
    case: dict[str, Any]
    script: list[tuple[str, int]]
    step: int = 0
    failure: str | None = None
    seen: bool = False  # the first GET shows script[0], each later one the next state

    def info(self) -> dict[str, Any]:
        status, progress = self.script[self.step]
        return {
            "jobID": self.id,
            "status": status,
            "type": "process",
            "processID": "cem-simulation",
            "message": "bond broke" if status == "failed" else "",
            "created": "2026-01-01T00:00:00Z",
            "updated": "2026-01-01T00:00:01Z",
            "progress": progress,
            "links": [{"href": f"/jobs/{self.id}", "rel": "self"}],
            **({"failure": self.failure} if status == "failed" and self.failure else {}),
        }

    def etag(self) -> str:
        return '"' + hashlib.sha1(repr(self.script[self.step]).encode()).hexdigest()[:12] + '"'


XDMF = (
    b'<?xml version="1.0" ?>\n<Xdmf Version="3.0"><Domain><Grid Name="elements"><Geometry>'
    b'<DataItem Format="HDF" Dimensions="1 2">trajectory.h5:/particles/elements/position/value'
    b"</DataItem></Geometry></Grid></Domain></Xdmf>\n"
)
"""The sidecar the fake serves: it names the trajectory as the service stores it."""


@dataclass
class FakeOGC:
    """The fake server. ``requests`` records every request seen, ``faults`` injects errors."""

    script: list[tuple[str, int]] = field(default_factory=lambda: list(DEFAULT_SCRIPT))
    sse: bool = False
    trajectory: bytes = bytes(range(256)) * 40  # 10 240 bytes
    cut_first_download: bool = False
    page_size: int = 2
    failure: str | None = None  # the ``failure`` member of failed jobs
    link_base: str = ""  # prefix of the manifest's hrefs and the ``next`` links
    jobs: dict[str, FakeJob] = field(default_factory=dict)
    keys: dict[str, str] = field(default_factory=dict)
    requests: list[httpx.Request] = field(default_factory=list)
    faults: list[tuple[str, httpx.Response | Exception]] = field(default_factory=list)
    _downloads: int = 0

    def transport(self) -> httpx.MockTransport:
        return httpx.MockTransport(self.handle)

    def handle(self, request: httpx.Request) -> httpx.Response:
        self.requests.append(request)
        path = request.url.path
        for i, (prefix, fault) in enumerate(self.faults):
            if path == prefix[:-1] if prefix.endswith("$") else path.startswith(prefix):
                del self.faults[i]
                if isinstance(fault, Exception):
                    raise fault
                return fault
        for (method, test), route in self._routes():
            if request.method == method and test(path):
                return route(request, path.strip("/").split("/"))
        return problem(404, "no such route")

    def _routes(self) -> list[tuple[tuple[str, Callable[[str], bool]], Callable]]:
        return [
            (("POST", lambda p: p == "/processes/cem-simulation/execution"), self._submit),
            (("GET", lambda p: p == "/jobs"), self._list),
            (("GET", lambda p: p.count("/") == 3 and p.endswith("/events")), self._events),
            (("GET", lambda p: p.count("/") == 4 and "/results/" in p), self._output),
            (("GET", lambda p: p.endswith("/results")), self._manifest),
            (("GET", lambda p: p.count("/") == 2), self._get),
            (("DELETE", lambda p: p.count("/") == 2), self._dismiss),
        ]

    def add_job(self, script: list[tuple[str, int]] | None = None) -> FakeJob:
        job = FakeJob(f"job{len(self.jobs):04d}", {}, list(script or self.script))
        job.failure = self.failure
        self.jobs[job.id] = job
        return job

    def _job(self, job_id: str) -> FakeJob | httpx.Response:
        job = self.jobs.get(job_id)
        return job or problem(404, "no such job", f"{OGC_EXC}/no-such-job")

    def _submit(self, request: httpx.Request, _: list[str]) -> httpx.Response:
        key = request.headers.get("idempotency-key")
        if key in self.keys:
            job = self.jobs[self.keys[key]]
        else:
            job = self.add_job()
            job.case = json.loads(request.content)["inputs"]["case"]
            if key:
                self.keys[key] = job.id
        return httpx.Response(201, json=job.info(), headers={"Location": f"/jobs/{job.id}"})

    def _get(self, request: httpx.Request, parts: list[str]) -> httpx.Response:
        job = self._job(parts[1])
        if isinstance(job, httpx.Response):
            return job
        if job.seen:
            job.step = min(job.step + 1, len(job.script) - 1)
        job.seen = True
        if request.headers.get("if-none-match") == job.etag():
            return httpx.Response(304, headers={"ETag": job.etag()})
        return httpx.Response(200, json=job.info(), headers={"ETag": job.etag()})

    def _dismiss(self, _: httpx.Request, parts: list[str]) -> httpx.Response:
        job = self._job(parts[1])
        if isinstance(job, httpx.Response):
            return job
        job.script, job.step = [("dismissed", job.script[job.step][1])], 0
        return httpx.Response(200, json=job.info())

    def _list(self, request: httpx.Request, _: list[str]) -> httpx.Response:
        offset = int(request.url.params.get("offset", 0))
        limit = int(request.url.params.get("limit", self.page_size))
        wanted = request.url.params.get_list("status")
        jobs = [j for j in self.jobs.values() if not wanted or j.info()["status"] in wanted]
        page = jobs[offset : offset + limit]
        links = [{"href": str(request.url), "rel": "self"}]
        if offset + limit < len(jobs):
            query = f"offset={offset + limit}&limit={limit}" + "".join(
                f"&status={s}" for s in wanted
            )
            links.append({"href": f"{self.link_base}/jobs?{query}", "rel": "next"})
        return httpx.Response(200, json={"jobs": [j.info() for j in page], "links": links})

    def _events(self, _: httpx.Request, parts: list[str]) -> httpx.Response:
        job = self._job(parts[1])
        if isinstance(job, httpx.Response):
            return job
        if not self.sse:
            return problem(404, "no such route")
        lines = [": keep-alive\n\n"]
        for step in range(job.step, len(job.script)):
            job.step = step
            lines.append(f"event: status\ndata: {json.dumps(job.info())}\n\n")
        return httpx.Response(
            200, content="".join(lines).encode(), headers={"content-type": "text/event-stream"}
        )

    def outputs(self, job_id: str) -> dict[str, tuple[str, bytes]]:
        curve = {
            "height": [1.0, 0.99, 0.98],
            "load": [0.0, 5.0e6, 2.0e6],
            "units": {"height": "cm", "load": "dyn/cm"},
            "peak": {"load": 5.0e6, "height": 0.99, "time": 1e-3},
        }
        return {
            "trajectory": ("application/x-hdf5", self.trajectory),
            "trajectory-xdmf": ("application/xml", XDMF),
            "ph-curve": ("application/json", json.dumps(curve).encode()),
            "summary": ("application/json", json.dumps({"job": job_id, "steps": 10}).encode()),
            "events": ("application/json", json.dumps([{"kind": "bond_break"}]).encode()),
        }

    def _ready(self, job_id: str) -> FakeJob | httpx.Response:
        job = self._job(job_id)
        if isinstance(job, httpx.Response):
            return job
        status = job.info()["status"]
        if status == "failed":
            return problem(500, "job failed", f"{OGC_EXC}/job-failed", detail="bond broke")
        if status != "successful":
            return problem(404, "result not ready", f"{OGC_EXC}/result-not-ready")
        return job

    def _manifest(self, _: httpx.Request, parts: list[str]) -> httpx.Response:
        job = self._ready(parts[1])
        if isinstance(job, httpx.Response):
            return job
        doc = {
            name: {
                "href": f"{self.link_base}/jobs/{job.id}/results/{name}",
                "type": media,
                "size": len(data),
                "sha256": hashlib.sha256(data).hexdigest(),
            }
            for name, (media, data) in self.outputs(job.id).items()
        }
        return httpx.Response(200, json=doc)

    def _output(self, request: httpx.Request, parts: list[str]) -> httpx.Response:
        job = self._ready(parts[1])
        if isinstance(job, httpx.Response):
            return job
        media, data = self.outputs(job.id)[parts[3]]
        etag = '"v1"'
        start = 0
        rng = request.headers.get("range")
        if rng and request.headers.get("if-range", etag) == etag:
            start = int(rng.removeprefix("bytes=").split("-")[0])
        self._downloads += 1
        cut = self.cut_first_download and self._downloads == 1
        body = data[start : len(data) // 2] if cut else data[start:]
        headers = {"content-type": media, "ETag": etag}
        if start:
            headers["content-range"] = f"bytes {start}-{len(data) - 1}/{len(data)}"
        return httpx.Response(
            206 if start else 200, stream=BrokenStream(body, cut), headers=headers
        )
