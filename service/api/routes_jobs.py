"""Execute, list, status (with ETag), dismiss, and the server-sent-events status stream."""

from __future__ import annotations

import asyncio
import base64
import math
import time
from collections.abc import AsyncIterator, Iterator
from contextlib import contextmanager
from typing import Annotated, Any, Literal

import anyio
from fastapi import APIRouter, Depends, Header, Query, Request
from fastapi.responses import JSONResponse, Response
from fastapi.sse import EventSourceResponse, ServerSentEvent

from cem_service.admission import QuotaExceeded, admit, request_hash
from cem_service.api.deps import Owner, State
from cem_service.api.filters import JobFilter, filtered_page, parse_datetime
from cem_service.api.problems import Problem, problem_responses
from cem_service.api.schemas import ExecuteRequest, JobList, StatusInfo
from cem_service.api.views import PROCESS_ID, etag_matches, status_etag, status_info
from cem_service.store import TERMINAL, IdempotencyConflict, JobRecord, TooManyActiveJobs

__all__ = [
    "Job",
    "get_job_or_404",
    "invalid_input",
    "over_quota",
    "router",
    "submit_problems",
    "submitted",
]

router = APIRouter(tags=["jobs"])
SSE_MAX_S = 3600.0  # a stream closes after an hour; EventSource reconnects by itself


def get_job_or_404(jobID: str, state: State, owner: Owner) -> JobRecord:
    """The caller's job ``jobID``; 404 for an unknown job and for another owner's alike."""
    job = state.store.get(jobID, owner=owner)
    if job is None:
        raise Problem(404, "no-such-job", "No such job", f"no job {jobID!r}")
    return job


Job = Annotated[JobRecord, Depends(get_job_or_404)]


def _status_response(
    job: JobRecord, status_code: int = 200, headers: dict[str, str] | None = None
) -> JSONResponse:
    return JSONResponse(
        status_info(job),
        status_code=status_code,
        headers={"ETag": status_etag(job), "Cache-Control": "no-cache", **(headers or {})},
    )


@router.post(
    "/processes/{processID}/execution",
    status_code=201,
    response_model=StatusInfo,
    responses=problem_responses(400, 401, 404, 413, 422, 429),
)
def execute(
    processID: str,
    body: ExecuteRequest,
    request: Request,
    state: State,
    owner: Owner,
    idempotency_key: Annotated[str | None, Header(max_length=255)] = None,
    prefer: Annotated[str | None, Header(max_length=1000)] = None,
) -> JSONResponse:
    """Submit a case; the job is committed to the table before the 201 is sent. Execution is
    always asynchronous: ``Prefer: respond-async`` is honoured (``Preference-Applied``),
    ``wait`` is not."""
    from cem_core.errors import CaseError

    if processID != PROCESS_ID:
        raise Problem(404, "no-such-process", "No such process", f"no process {processID!r}")
    case = body.inputs.case
    try:
        cost = admit(case, state.settings)
    except CaseError as exc:
        raise invalid_input(exc, "inputs.case.") from exc
    except QuotaExceeded as exc:
        raise over_quota(exc) from exc
    with submit_problems(state, idempotency_key):
        job, created = state.store.submit(
            owner=owner,
            process_id=PROCESS_ID,
            case=case,
            idem_key=idempotency_key,
            request_hash=request_hash(body.model_dump(mode="json")),
            cost=cost,
            max_active=state.settings.max_active_jobs_per_owner,
        )
    return submitted(request, state, job, created, prefer)


def invalid_input(exc: Any, prefix: str = "", title: str = "Invalid case") -> Problem:
    """A CaseError as the 422 naming each field (``prefix`` + the error's field), in its
    ``errors`` and its detail alike."""
    errors = [{"field": f"{prefix}{e['field']}", "message": e["message"]} for e in exc.errors]
    detail = "; ".join(f"{e['field']}: {e['message']}" for e in errors)
    return Problem(422, "invalid-input", title, detail, errors=errors)


def over_quota(exc: QuotaExceeded) -> Problem:
    return Problem(
        422,
        "quota",
        "Case exceeds the server's quota",
        str(exc),
        limit=exc.limit,
        allowed=exc.allowed,
        requested=exc.requested,
    )


@contextmanager
def submit_problems(state: Any, idempotency_key: str | None) -> Iterator[None]:
    """The table's refusals of a submit as problems: a reused key (422), too many jobs (429)."""
    try:
        yield
    except IdempotencyConflict as exc:
        raise Problem(
            422,
            "idempotency",
            "Idempotency-Key reused with another body",
            f"key {idempotency_key!r} was first used with a different request",
        ) from exc
    except TooManyActiveJobs as exc:
        raise Problem(
            429,
            "too-many-jobs",
            "Too many active jobs",
            str(exc),
            headers={"Retry-After": str(state.settings.retry_after_s)},
            limit="max_active_jobs_per_owner",
            allowed=exc.limit,
        ) from exc


def submitted(
    request: Request, state: Any, job: JobRecord, created: bool, prefer: str | None
) -> JSONResponse:
    """The 201 of a committed job: Location, Preference-Applied, Idempotent-Replayed."""
    if created:
        state.supervisor.wake()
    extra = {"Location": str(request.url_for("get_job", jobID=job.id))}
    if "respond-async" in _preferences(prefer):
        extra["Preference-Applied"] = "respond-async"
    if not created:
        extra["Idempotent-Replayed"] = "true"
    return _status_response(job, 201, extra)


def _preferences(prefer: str | None) -> set[str]:
    """The preference names of a ``Prefer`` header (RFC 7240), lower case, values dropped."""
    return {p.split(";")[0].split("=")[0].strip().lower() for p in (prefer or "").split(",")}


def _cursor(created: float, job_id: str) -> str:
    return base64.urlsafe_b64encode(f"{created!r}|{job_id}".encode()).decode()


def _parse_cursor(text: str) -> tuple[float, str]:
    try:
        created, _, job_id = base64.urlsafe_b64decode(text.encode()).decode().partition("|")
        return float(created), job_id
    except ValueError as exc:
        raise Problem(400, "invalid-parameter", "Invalid parameter", "bad 'page' cursor") from exc


@router.get(
    "/jobs",
    response_model=JobList,
    responses=problem_responses(400, 401),
    response_model_exclude_none=True,
)
def list_jobs(
    request: Request,
    state: State,
    owner: Owner,
    status: Annotated[list[str] | None, Query()] = None,
    processID: Annotated[
        list[Literal["cem-simulation", "cem-sweep", "cem-converge"]] | None, Query()
    ] = None,
    type: Annotated[list[Literal["process"]] | None, Query()] = None,
    datetime: Annotated[
        str | None,
        Query(
            max_length=100,
            description="RFC 3339 instant or interval (start/end, '..' open) "
            "on the jobs' created time",
        ),
    ] = None,
    minDuration: Annotated[int | None, Query(ge=0, description="[s] at least")] = None,
    maxDuration: Annotated[int | None, Query(ge=0, description="[s] at most")] = None,
    limit: Annotated[int, Query(ge=1, le=1000)] = 10,
    page: Annotated[str | None, Query(max_length=200)] = None,
) -> dict[str, Any]:
    """The caller's jobs, newest first; follow the ``next`` link for more. ``minDuration``
    and ``maxDuration`` select running and finished jobs by their running time."""
    bad = sorted(set(status or []) - {"accepted", "running", *TERMINAL})
    if bad:
        raise Problem(
            400,
            "invalid-parameter",
            "Invalid parameter",
            f"unknown status {bad}",
            errors=[{"field": "query.status", "message": f"unknown status {bad}"}],
        )
    if minDuration is not None and maxDuration is not None and minDuration > maxDuration:
        raise Problem(
            400,
            "invalid-parameter",
            "Invalid parameter",
            "minDuration is greater than maxDuration",
            errors=[{"field": "query.minDuration", "message": "above maxDuration"}],
        )
    durations = None
    if minDuration is not None or maxDuration is not None:
        durations = (
            float(minDuration or 0),
            math.inf if maxDuration is None else float(maxDuration),
        )
    job_filter = JobFilter(
        created=parse_datetime(datetime) if datetime else (-math.inf, math.inf),
        duration=durations,
        statuses=tuple(status or ()),
    )
    jobs, after = filtered_page(
        state.store, owner, job_filter, processID, limit, _parse_cursor(page) if page else None
    )
    links = [
        {
            "href": str(request.url.path) + (f"?{request.url.query}" if request.url.query else ""),
            "rel": "self",
            "type": "application/json",
        }
    ]
    if after is not None:
        nxt = request.url.include_query_params(page=_cursor(*after))
        links.append({"href": f"{nxt.path}?{nxt.query}", "rel": "next", "type": "application/json"})
    return {"jobs": [status_info(j) for j in jobs], "links": links}


@router.get("/jobs/{jobID}", response_model=StatusInfo, responses=problem_responses(304, 401, 404))
def get_job(job: Job, if_none_match: Annotated[str | None, Header()] = None) -> Response:
    """The job's statusInfo, with an ETag; ``If-None-Match`` answers 304 when unchanged."""
    etag = status_etag(job)
    if etag_matches(if_none_match, etag):
        return Response(status_code=304, headers={"ETag": etag})
    return _status_response(job)


@router.delete("/jobs/{jobID}", response_model=StatusInfo, responses=problem_responses(401, 404))
def dismiss(jobID: str, state: State, owner: Owner) -> JSONResponse:
    """Dismiss: a queued job at once; a running one is stopped; results are removed. A
    study's member jobs are dismissed (or removed) with it."""
    found = state.store.dismiss(jobID, owner=owner)
    if found is None:
        raise Problem(404, "no-such-job", "No such job", f"no job {jobID!r}")
    job, _previous = found
    state.supervisor.wake()
    state.supervisor.discard_results(job)
    if job.is_study:  # its members went with it
        for member in state.store.members_of(job.id):
            state.supervisor.discard_results(member)
    return _status_response(job)


@router.get(
    "/jobs/{jobID}/events",
    response_class=EventSourceResponse,
    responses=problem_responses(401, 404),
)
async def events(
    job: Job,
    state: State,
    owner: Owner,
    last_event_id: Annotated[str | None, Header()] = None,
) -> AsyncIterator[ServerSentEvent]:
    """Server-sent events: ``status`` (data = statusInfo) on every change; the stream ends
    after a terminal status. Clients may always fall back to polling ``/jobs/{jobID}``."""
    job_id = job.id
    sent = last_event_id
    deadline = time.monotonic() + SSE_MAX_S
    while True:
        if str(job.version) != sent:
            sent = str(job.version)
            yield ServerSentEvent(event="status", data=status_info(job), id=sent, retry=1000)
        if job.status in TERMINAL or time.monotonic() > deadline:
            return
        await asyncio.sleep(0.25)
        fresh = await anyio.to_thread.run_sync(lambda: state.store.get(job_id, owner=owner))
        if fresh is None:
            return
        job = fresh
