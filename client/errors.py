"""Errors raised by :mod:`cem_client`.

Every HTTP error answer of the service is an RFC 9457 problem document; the client turns it
into the exception keyed on its status code (and, for 404, on the problem ``type``). The
problem is kept whole on ``err.problem``.

    CemClientError
    ├── APIConnectionError          no HTTP answer after the retries, or a redirect loop
    │   └── APITimeoutError         ... because the connection or a read timed out
    ├── APIStatusError              the server answered with an error status (``.status``)
    │   ├── BadRequest              400
    │   ├── Unauthorized            401  missing or wrong bearer token
    │   ├── Forbidden               403
    │   ├── NotFound                404
    │   │   ├── NoSuchJob           404  type .../no-such-job
    │   │   └── ResultNotReady      404  type .../result-not-ready (job still running)
    │   ├── Conflict                409  same Idempotency-Key still in flight
    │   ├── Gone                    410  the results were removed (job dismissed)
    │   ├── PayloadTooLarge         413  the case is larger than the server accepts
    │   ├── InvalidCase             422  ``.errors`` lists ``{"field", "message"}``; also the
    │   │                                results of a job that failed on its input
    │   ├── RateLimited             429  ``.retry_after`` in seconds, if the server said
    │   └── ServerError             5xx
    ├── JobError                    the job reached a terminal state other than successful
    │   ├── JobFailed               status ``failed``; ``.problem`` from the server
    │   └── JobDismissed            status ``dismissed`` (cancelled)
    ├── WaitTimeout                 ``wait(timeout=...)`` ran out before a terminal state
    └── DownloadCorrupt             the bytes do not match the manifest's size or sha256

Retried before anything is raised (``max_retries``, 0.5 s → 8 s backoff with jitter, honouring
``Retry-After`` up to 60 s; a longer one is raised at once): connection errors and 408, 409,
429 and 5xx answers, except the results of a failed job (problem type ``...job-failed``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from cem_client.models import Job, Problem

__all__ = [
    "APIConnectionError",
    "APIStatusError",
    "APITimeoutError",
    "BadRequest",
    "CemClientError",
    "Conflict",
    "DownloadCorrupt",
    "Forbidden",
    "Gone",
    "InvalidCase",
    "JobDismissed",
    "JobError",
    "JobFailed",
    "NoSuchJob",
    "NotFound",
    "PayloadTooLarge",
    "RateLimited",
    "ResultNotReady",
    "ServerError",
    "Unauthorized",
    "WaitTimeout",
    "error_for_status",
]


class CemClientError(Exception):
    """Base of every error raised on purpose by the client."""


class APIConnectionError(CemClientError):
    """No HTTP answer: connection refused, reset, or a protocol error, after every retry."""


class APITimeoutError(APIConnectionError):
    """The connection or a read timed out, after every retry."""


class APIStatusError(CemClientError):
    """The server answered with an error status. ``problem`` is its problem document."""

    status: int = 0

    def __init__(self, problem: Problem, *, headers: dict[str, str] | None = None) -> None:
        self.problem = problem
        self.status = problem.status or type(self).status
        self.headers = headers or {}
        title = problem.title or "HTTP error"
        detail = f": {problem.detail}" if problem.detail else ""
        super().__init__(f"{self.status} {title}{detail}")


class BadRequest(APIStatusError):
    status = 400


class Unauthorized(APIStatusError):
    status = 401


class Forbidden(APIStatusError):
    status = 403


class NotFound(APIStatusError):
    status = 404


class NoSuchJob(NotFound):
    """The job id is unknown to the server (OGC ``no-such-job``)."""


class ResultNotReady(NotFound):
    """The job has no results yet (OGC ``result-not-ready``)."""


class Conflict(APIStatusError):
    status = 409


class Gone(APIStatusError):
    status = 410


class PayloadTooLarge(APIStatusError):
    status = 413


class InvalidCase(APIStatusError):
    """The case failed the server's validation; ``errors`` names every field."""

    status = 422

    @property
    def errors(self) -> list[dict[str, str]]:
        return [e.model_dump() for e in (self.problem.errors or [])]

    def __str__(self) -> str:
        # the errors name each field in full; the service's detail repeats them, shortened
        if not self.errors:
            return super().__str__()
        fields = "; ".join(f"{e['field']}: {e['message']}" for e in self.errors)
        return f"{self.status} {self.problem.title or 'Invalid case'}: {fields}"


class RateLimited(APIStatusError):
    """Too many requests. ``retry_after`` [s] is what the server asked for, or None."""

    status = 429

    @property
    def retry_after(self) -> float | None:
        from cem_client._base import parse_retry_after

        return parse_retry_after(self.headers)


class ServerError(APIStatusError):
    status = 500


class JobError(CemClientError):
    """The job ended without results. ``job`` is its last statusInfo."""

    def __init__(self, job: Job, message: str) -> None:
        self.job = job
        super().__init__(message)


class JobFailed(JobError):
    """The job failed. ``problem`` is the server's problem document for it (or None)."""

    def __init__(self, job: Job, problem: Problem | None = None) -> None:
        self.problem = problem
        why = (problem.detail or problem.title) if problem is not None else None
        super().__init__(job, f"job {job.job_id} failed: {why or job.message or 'no detail'}")


class JobDismissed(JobError):
    """The job was dismissed (cancelled) before it finished."""

    def __init__(self, job: Job) -> None:
        super().__init__(job, f"job {job.job_id} was dismissed: {job.message or 'cancelled'}")


class WaitTimeout(CemClientError, TimeoutError):
    """``wait`` gave up after ``timeout`` seconds; ``job`` is the last status seen."""

    def __init__(self, job: Job | None, timeout: float) -> None:
        self.job = job
        state = f" (last status {job.status}, {job.progress or 0}%)" if job is not None else ""
        super().__init__(f"job did not finish within {timeout:g} s{state}")


class DownloadCorrupt(CemClientError):
    """The downloaded bytes differ from the manifest (size or sha256)."""

    def __init__(self, path: Any, expected: str, actual: str) -> None:
        self.path = path
        self.expected = expected
        self.actual = actual
        super().__init__(f"{path}: expected {expected}, got {actual}")


_BY_STATUS: dict[int, type[APIStatusError]] = {
    400: BadRequest,
    401: Unauthorized,
    403: Forbidden,
    404: NotFound,
    409: Conflict,
    410: Gone,
    413: PayloadTooLarge,
    422: InvalidCase,
    429: RateLimited,
}


def error_for_status(status: int, problem_type: str | None) -> type[APIStatusError]:
    """The exception class for an error answer, from its status and problem ``type``."""
    if status == 404 and problem_type:
        if problem_type.endswith("no-such-job"):
            return NoSuchJob
        if problem_type.endswith("result-not-ready"):
            return ResultNotReady
    if status >= 500:
        return ServerError
    return _BY_STATUS.get(status, APIStatusError)
