"""What the sync and async clients share: configuration, the retry policy, case encoding,
problem decoding, the SSE decoder, and the state machines of ``wait`` and ``download``.

Nothing here does I/O on the network; :mod:`cem_client._sync` and :mod:`cem_client._async`
drive these pieces with ``httpx.Client`` and ``httpx.AsyncClient``.
"""

from __future__ import annotations

import email.utils
import hashlib
import json
import os
import random
import time
import uuid
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import urljoin

import httpx

from cem_client import errors
from cem_client.models import Job, JobStatus, OutputRef, Problem
from cem_core.documents import read_file

PROCESS_ID = "cem-simulation"
DEFAULT_TIMEOUT = httpx.Timeout(30.0, connect=5.0)
RETRY_STATUSES = frozenset({408, 409, 429, 500, 502, 503, 504})
RETRY_EXCEPTIONS = (httpx.TimeoutException, httpx.NetworkError, httpx.RemoteProtocolError)
DEFAULT_PORTS = {"http": 80, "https": 443}
SUFFIX_BY_TYPE = {
    "application/x-hdf5": ".h5",
    "application/x-hdf": ".h5",
    "application/xml": ".xmf",
    "application/x-xdmf+xml": ".xmf",
    "application/json": ".json",
    "text/csv": ".csv",
    "image/png": ".png",
}


def parse_retry_after(headers: Mapping[str, str] | None) -> float | None:
    """Seconds to wait from ``Retry-After`` (delta-seconds or HTTP-date) or ``retry-after-ms``."""
    if not headers:
        return None
    lower = {k.lower(): v for k, v in headers.items()}
    if (ms := lower.get("retry-after-ms")) is not None:
        try:
            return max(0.0, float(ms) / 1000.0)
        except ValueError:
            pass
    value = lower.get("retry-after")
    if value is None:
        return None
    try:
        return max(0.0, float(value))
    except ValueError:
        pass
    try:
        when = email.utils.parsedate_to_datetime(value)
    except (TypeError, ValueError):
        return None
    return max(0.0, when.timestamp() - time.time())


@dataclass(frozen=True)
class RetryPolicy:
    """Bounded retries: ``max_retries`` after the first try, backoff ``initial`` ×2 per retry
    up to ``max_delay`` [s], each delay shortened by up to ``jitter`` (a fraction). A
    ``Retry-After`` of at most ``max_retry_after`` [s] is honoured as given; a longer one is
    not waited out inside a call: the error is raised, with ``retry_after`` on it."""

    max_retries: int = 2
    initial: float = 0.5
    max_delay: float = 8.0
    jitter: float = 0.25
    max_retry_after: float = 60.0

    def backoff(self, attempt: int) -> float:
        """Delay before retry number ``attempt + 1`` when the server gave no Retry-After."""
        base = min(self.initial * 2.0**attempt, self.max_delay)
        return base * (1.0 - self.jitter * random.random())

    def delay(self, attempt: int, headers: Mapping[str, str] | None = None) -> float:
        after = parse_retry_after(headers)
        return after if after is not None else self.backoff(attempt)

    def should_retry(
        self, attempt: int, status: int | None, headers: Mapping[str, str] | None = None
    ) -> bool:
        """``status`` None means a connection error."""
        if attempt >= self.max_retries:
            return False
        after = parse_retry_after(headers)
        if after is not None and after > self.max_retry_after:
            return False
        return status is None or status in RETRY_STATUSES or status >= 500


def connection_error(exc: Exception) -> errors.APIConnectionError:
    cls = errors.APITimeoutError if isinstance(exc, httpx.TimeoutException) else None
    cls = cls or errors.APIConnectionError
    return cls(f"{type(exc).__name__}: {exc}")


def problem_of(response: httpx.Response) -> Problem:
    """The problem document of an error answer; a synthetic one if the body is not JSON."""
    try:
        doc = response.json()
    except (ValueError, UnicodeDecodeError):
        doc = None
    if isinstance(doc, dict):
        doc.setdefault("status", response.status_code)
        if "detail" in doc and not isinstance(doc["detail"], str):
            doc["detail"] = json.dumps(doc["detail"])  # FastAPI's default 422 shape
        try:
            return Problem.model_validate(doc)
        except ValueError:
            pass
    text = response.text[:500] if response.content else None
    return Problem(status=response.status_code, title=response.reason_phrase, detail=text)


def transient(response: httpx.Response) -> bool:
    """False for an error that a retry cannot change although its status is retryable: the
    results of a job that failed (problem type ``...job-failed``, 500 or 422)."""
    if "json" not in response.headers.get("content-type", ""):
        return True
    return not problem_of(response).type.endswith("job-failed")


def raise_for_problem(response: httpx.Response) -> None:
    """Raise the :mod:`cem_client.errors` class for an error answer (status ≥ 400)."""
    if response.status_code < 400:
        return
    problem = problem_of(response)
    cls = errors.error_for_status(response.status_code, problem.type)
    raise cls(problem, headers=dict(response.headers))


def load_case_file(path: Path) -> dict[str, Any]:
    """A case from a JSON, YAML or TOML file, read as ``cem run`` reads it; raises
    ValueError naming the file."""
    doc = read_file(path)
    if not isinstance(doc, dict):
        raise ValueError(f"{path}: a case file holds one mapping of fields (a JSON object)")
    return doc


def case_payload(case: Any) -> dict[str, Any]:
    """The execute body for ``case``: a dict, an object with ``model_dump`` (a
    ``cem_core.Case``), or a path to a JSON, YAML or TOML case file."""
    if isinstance(case, str | os.PathLike):
        case = load_case_file(Path(case))
    elif hasattr(case, "model_dump"):
        case = case.model_dump(mode="json")
    if not isinstance(case, Mapping):
        raise TypeError(f"case must be a dict, a Case or a path, not {type(case).__name__}")
    return {"inputs": {"case": dict(case)}}


SWEEP, CONVERGE = "cem-sweep", "cem-converge"
STUDY_RESULT = {SWEEP: "table", CONVERGE: "report"}  # the output a study's method returns


def sweep_inputs(
    case: Any, grids: Mapping[str, Iterable[Any]], overrides: Iterable[str] | None
) -> dict[str, Any]:
    """The inputs of ``cem-sweep``: the case, each field's values, the overrides of every
    member (``KEY=VALUE``, as ``--set``)."""
    return {
        "case": case_payload(case)["inputs"]["case"],
        "grids": {field: list(values) for field, values in grids.items()},
        "set": list(overrides or []),
    }


def converge_inputs(
    case: Any,
    quantities: Iterable[str],
    tol: str | float,
    rungs: int,
    coarsest: float | None,
    overrides: Iterable[str] | None,
) -> dict[str, Any]:
    """The inputs of ``cem-converge`` (docs/STUDIES.md)."""
    return {
        "case": case_payload(case)["inputs"]["case"],
        "quantities": list(quantities),
        "tol": tol,
        "rungs": rungs,
        "coarsest": coarsest,
        "set": list(overrides or []),
    }


def new_idempotency_key() -> str:
    return str(uuid.uuid4())


def resolve(base: httpx.URL | str, href: str) -> str:
    """An href from the server, resolved against the URL it came from (RFC 3986)."""
    return urljoin(str(base), href)


def origin(url: httpx.URL) -> tuple[str, str, int | None]:
    """The origin of ``url`` (RFC 6454): scheme, host, port (the scheme's default if none)."""
    return url.scheme, url.host, url.port or DEFAULT_PORTS.get(url.scheme)


class OriginCredentials:
    """The bearer token goes only to the origin the client was configured with.

    Applied to every request the client sends, each hop of a redirect included (an httpx
    request hook), so that no href, ``next`` link or ``Location`` a server names can carry
    the token elsewhere: a request to another origin (another host, port or scheme; an
    http → https upgrade too, stricter than httpx and requests) goes without it."""

    def __init__(self, base_url: str, token: str | None) -> None:
        self.origin = origin(httpx.URL(base_url))
        self._authorization = f"Bearer {token}" if token else None

    def apply(self, request: httpx.Request) -> None:
        if self._authorization and origin(request.url) == self.origin:
            request.headers["Authorization"] = self._authorization
        else:
            request.headers.pop("Authorization", None)

    async def apply_async(self, request: httpx.Request) -> None:
        self.apply(request)


TRAJECTORY, XDMF = "trajectory", "trajectory-xdmf"
_STEM = {XDMF: TRAJECTORY}  # the sidecar's default name is the trajectory's, beside it


def default_output_path(job_id: str, output: str, ref: OutputRef, path: Path | None) -> Path:
    media = (ref.type or "").split(";")[0].strip().lower()
    name = f"{job_id}-{_STEM.get(output, output)}{SUFFIX_BY_TYPE.get(media, '')}"
    if path is None:
        return Path.cwd() / name
    path = Path(path)
    return path / name if path.is_dir() else path


def sidecar_path(trajectory: Path) -> Path:
    """Where the XDMF sidecar of a trajectory saved at ``trajectory`` goes: beside it, as
    ``<stem>.xmf``."""
    xmf = trajectory.with_suffix(".xmf")
    if xmf == trajectory:
        raise ValueError(f"{trajectory}: the trajectory needs another name than its sidecar's")
    return xmf


def name_trajectory(xmf: Path, h5_name: str) -> None:
    """Make the XDMF file ``xmf`` refer to its HDF5 data as ``h5_name``, the name of the
    file beside it: a server names the file as it serves it, and the client may save it
    under another name. Raises ValueError for a file that is not XML."""
    try:
        tree = ET.parse(xmf)
    except ET.ParseError as exc:
        raise ValueError(f"{xmf}: not an XDMF file ({exc})") from None
    for item in tree.iter("DataItem"):
        if item.get("Format") == "HDF" and item.text and ":" in item.text:
            item.text = f"{h5_name}:{item.text.strip().partition(':')[2]}"
    tmp = xmf.with_name(xmf.name + ".tmp")
    tree.write(tmp, encoding="utf-8", xml_declaration=True)
    tmp.replace(xmf)


@dataclass
class SSEEvent:
    event: str = "message"
    data: str = ""
    id: str | None = None
    retry: int | None = None


@dataclass
class SSEDecoder:
    """Incremental ``text/event-stream`` decoder (WHATWG HTML §9.2.6): feed it lines without
    their line terminator; it returns an event at each blank line that ends one."""

    _event: str = ""
    _data: list[str] = field(default_factory=list)
    _id: str | None = None
    _retry: int | None = None

    def feed(self, line: str) -> SSEEvent | None:
        if line == "":
            if not self._data and not self._event:
                return None
            ev = SSEEvent(self._event or "message", "\n".join(self._data), self._id, self._retry)
            self._event, self._data = "", []
            return ev
        if line.startswith(":"):
            return None  # comment / keep-alive
        name, _, value = line.partition(":")
        value = value.removeprefix(" ")
        if name == "event":
            self._event = value
        elif name == "data":
            self._data.append(value)
        elif name == "id" and "\0" not in value:
            self._id = value
        elif name == "retry" and value.isdigit():
            self._retry = int(value)
        return None


def status_from_event(ev: SSEEvent) -> Job | None:
    """The statusInfo carried by an SSE ``status`` (or unnamed) event, else None."""
    if ev.event not in ("status", "message") or not ev.data.strip():
        return None
    try:
        return Job.model_validate_json(ev.data)
    except ValueError:
        return None


class _NullBar:
    def update_to(self, job: Job) -> None:
        pass

    def close(self) -> None:
        pass


class _Bar:
    def __init__(self, job_id: str) -> None:
        from tqdm.auto import tqdm

        self._bar = tqdm(total=100, desc=f"job {job_id[:8]}", unit="%", leave=True)

    def update_to(self, job: Job) -> None:
        self._bar.n = int(job.progress or (100 if job.status is JobStatus.SUCCESSFUL else 0))
        self._bar.set_postfix_str(str(job.status), refresh=False)
        self._bar.refresh()

    def close(self) -> None:
        self._bar.close()


class WaitState:
    """The bookkeeping of ``wait``: deadline, ETag, poll interval (0.5 s ×1.5 up to 5 s,
    reset when the status changes) and the progress bar."""

    POLL_FIRST = 0.5
    POLL_MAX = 5.0

    def __init__(self, job_id: str, timeout: float | None, progress: bool) -> None:
        self.job_id = job_id
        self.timeout = timeout
        self.deadline = None if timeout is None else time.monotonic() + timeout
        self.etag: str | None = None
        self.job: Job | None = None
        self.last_headers: Mapping[str, str] | None = None
        self.polled = False
        self._poll = self.POLL_FIRST
        self.bar: _Bar | _NullBar = _Bar(job_id) if progress else _NullBar()

    def remaining(self) -> float | None:
        return None if self.deadline is None else self.deadline - time.monotonic()

    def check_deadline(self) -> None:
        left = self.remaining()
        if left is not None and left <= 0:
            raise errors.WaitTimeout(self.job, self.timeout or 0.0)

    def read_timeout(self, default: httpx.Timeout) -> httpx.Timeout:
        """The per-request timeout, shortened so that no read outlives the deadline."""
        left = self.remaining()
        if left is None:
            return default
        read = default.read if default.read is not None else left
        return httpx.Timeout(
            connect=default.connect,
            read=max(0.05, min(read, left)),
            write=default.write,
            pool=default.pool,
        )

    def update(self, job: Job, etag: str | None = None) -> bool:
        """Record a new status; True if it is terminal."""
        if self.job is None or (job.status, job.progress) != (self.job.status, self.job.progress):
            self._poll = self.POLL_FIRST
        self.job = job
        if etag:
            self.etag = etag
        self.bar.update_to(job)
        return job.done

    def poll_delay(self, headers: Mapping[str, str] | None) -> float:
        after = parse_retry_after(headers)
        delay = after if after is not None else self._poll
        self._poll = min(self._poll * 1.5, self.POLL_MAX)
        left = self.remaining()
        return delay if left is None else max(0.0, min(delay, left))

    def outcome(self, problem: Problem | None = None) -> Job:
        """The successful job, or the JobFailed / JobDismissed it deserves."""
        job = self.job
        assert job is not None and job.done
        if job.status is JobStatus.FAILED:
            raise errors.JobFailed(job, problem)
        if job.status is JobStatus.DISMISSED:
            raise errors.JobDismissed(job)
        return job


class DownloadState:
    """A download into ``<path>.part`` with a ``<path>.part.json`` sidecar that remembers the
    manifest's sha256 and the server's validator (ETag or Last-Modified), so that a later call
    can resume with ``Range`` + ``If-Range``. ``finish`` checks size and sha256, then renames."""

    def __init__(self, path: Path, ref: OutputRef, *, resume: bool) -> None:
        self.path = path
        self.ref = ref
        self.part = path.with_name(path.name + ".part")
        self.meta = path.with_name(path.name + ".part.json")
        self.validator: str | None = None
        self.offset = 0
        self.resumed_from = 0
        self._hash = hashlib.sha256()
        if resume:
            self._adopt_partial()
        else:
            self.discard()

    def _adopt_partial(self) -> None:
        try:
            meta = json.loads(self.meta.read_text())
            size = self.part.stat().st_size
        except (OSError, ValueError):
            self.discard()
            return
        same = meta.get("sha256") == self.ref.sha256 and self.ref.sha256 is not None
        if not same or (self.ref.size is not None and size > self.ref.size):
            self.discard()
            return
        self.validator = meta.get("validator")
        with self.part.open("rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                self._hash.update(block)
        self.offset = self.resumed_from = size

    def discard(self) -> None:
        self.part.unlink(missing_ok=True)
        self.meta.unlink(missing_ok=True)
        self.offset = 0
        self.validator = None
        self._hash = hashlib.sha256()

    @property
    def complete(self) -> bool:
        return self.ref.size is not None and self.offset == self.ref.size

    def request_headers(self) -> dict[str, str]:
        if self.offset == 0:
            return {}
        headers = {"Range": f"bytes={self.offset}-"}
        if self.validator:
            headers["If-Range"] = self.validator
        return headers

    def begin(self, response: httpx.Response) -> None:
        """Adopt the answer: 206 from our offset appends, anything else restarts at byte 0."""
        start = _content_range_start(response.headers.get("content-range"))
        if not (response.status_code == 206 and start == self.offset):
            self.discard()
        validator = response.headers.get("etag") or response.headers.get("last-modified")
        if validator and not validator.startswith("W/"):
            self.validator = validator
        self.part.parent.mkdir(parents=True, exist_ok=True)
        self.meta.write_text(json.dumps({"sha256": self.ref.sha256, "validator": self.validator}))
        self.part.touch()

    def write(self, chunk: bytes, f: Any) -> None:
        f.write(chunk)
        self._hash.update(chunk)
        self.offset += len(chunk)

    def finish(self) -> Path:
        if self.ref.size is not None and self.offset != self.ref.size:
            self.discard()
            raise errors.DownloadCorrupt(self.path, f"{self.ref.size} bytes", f"{self.offset}")
        digest = self._hash.hexdigest()
        if self.ref.sha256 is not None and digest != self.ref.sha256.lower():
            self.discard()
            raise errors.DownloadCorrupt(self.path, f"sha256 {self.ref.sha256}", digest)
        os.replace(self.part, self.path)
        self.meta.unlink(missing_ok=True)
        return self.path


def _content_range_start(value: str | None) -> int | None:
    """First byte of ``Content-Range: bytes START-END/SIZE``."""
    if not value or not value.startswith("bytes "):
        return None
    try:
        return int(value[6:].split("-", 1)[0])
    except ValueError:
        return None


class BaseClient:
    """Configuration shared by :class:`CemClient` and :class:`AsyncCemClient`."""

    def __init__(
        self,
        base_url: str | None,
        token: str | None,
        timeout: float | httpx.Timeout | None,
        max_retries: int,
    ) -> None:
        base_url = base_url or os.environ.get("CEM_URL")
        if not base_url:
            raise ValueError("no server URL: pass base_url or set CEM_URL")
        self.base_url = base_url.rstrip("/") + "/"
        self.token = token if token is not None else os.environ.get("CEM_TOKEN") or None
        self.timeout = DEFAULT_TIMEOUT if timeout is None else httpx.Timeout(timeout)
        self.retry = RetryPolicy(max_retries=max_retries)
        self.credentials = OriginCredentials(self.base_url, self.token)

    @staticmethod
    def _headers() -> dict[str, str]:
        from cem_client import __version__

        return {"Accept": "application/json", "User-Agent": f"cem-client/{__version__}"}

    def _url(self, path: str) -> str:
        return resolve(self.base_url, path.lstrip("/"))

    def _job_url(self, job_id: str, suffix: str = "") -> str:
        return self._url(f"jobs/{job_id}{suffix}")
