"""Results: the manifest document and each output file (Range, ETag, If-None-Match)."""

from __future__ import annotations

import base64
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, Header, Query
from fastapi.responses import FileResponse, Response

from cem_service.api.deps import State
from cem_service.api.problems import Problem, problem_responses
from cem_service.api.routes_jobs import Job
from cem_service.api.schemas import ManifestEntry
from cem_service.api.views import etag_matches, public_manifest, public_message
from cem_service.outputs import OUTPUTS, STUDY_OUTPUTS, served_name
from cem_service.store import JobRecord

__all__ = ["router"]

router = APIRouter(tags=["results"])
_USER_ERROR_PREFIXES = (
    "invalid_case",
    "unstable",
    "non_finite",
    "energy",
    "history",
    "rotation",
    "numerical",
    "wall_clock_limit",
    "cpu_time_limit",
    "output_size_limit",
    "memory_limit",
)
_EXT = {"application/json": "json", "text/csv": "csv"}


def _ensure_successful(job: JobRecord) -> None:
    if job.status in ("accepted", "running"):
        raise Problem(
            404,
            "result-not-ready",
            "Result not ready",
            f"job {job.id} is {job.status} ({job.progress}%)",
        )
    if job.status == "dismissed":
        raise Problem(410, "results-removed", "Results removed", f"job {job.id} was dismissed")
    if job.status == "failed":
        user = (job.failure or "").startswith(_USER_ERROR_PREFIXES)
        # a full disk is the server's storage, not the case (RFC 4918's 507)
        code = 507 if job.failure == "disk_full" else 422 if user else 500
        raise Problem(
            code,
            "job-failed",
            "Job failed",
            public_message(job),
            failure=job.failure,
        )
    if not job.manifest or not job.result_dir:
        raise Problem(500, "internal", "Results missing", f"job {job.id} has no manifest")


@router.get(
    "/jobs/{jobID}/results",
    response_model=dict[str, ManifestEntry],
    responses=problem_responses(401, 404, 410, 422, 500, 507),
)
def results(job: Job) -> dict[str, Any]:
    """``{output: {href, type, size, sha256, alternates}}``: verify downloads with ``sha256``."""
    _ensure_successful(job)
    return public_manifest(job)


@router.get("/jobs/{jobID}/live", responses=problem_responses(401, 404))
def live(job: Job, state: State) -> Response:
    """A running job's P-H curve so far and its specimen at the latest sample (the worker
    rewrites it at most every ``interval_s`` seconds, by default 1; ``{step, time,
    interval_s, ph: {height, load, time, units}, specimen}``). 404 ``result-not-ready``
    before the first is written and once the job has ended: then read its ``ph-curve`` and
    ``snapshot`` outputs."""
    path = state.settings.work_dir / f"{job.id}.{job.attempt}" / "live.json"
    try:
        body = path.read_bytes() if job.status == "running" else None
    except OSError:  # not written yet, or the attempt just ended and its files went
        body = None
    if body is None:
        raise Problem(
            404,
            "result-not-ready",
            "No live view",
            f"job {job.id} is {job.status}"
            + (": nothing sampled yet" if job.status == "running" else ""),
        )
    return Response(body, media_type="application/json", headers={"Cache-Control": "no-store"})


def _negotiate(entry: dict[str, Any], accept: str | None, f: str | None) -> dict[str, Any]:
    """Pick the representation: ``?f=csv|json`` first, then the ``Accept`` q-values."""
    reps = [entry, *entry.get("alternates", [])]
    if f:
        for rep in reps:
            if _EXT.get(rep["type"], rep["file"].rsplit(".", 1)[-1]) == f:
                return rep
        raise Problem(
            400,
            "invalid-parameter",
            "Invalid parameter",
            f"f={f!r}; available: {[r['file'].rsplit('.', 1)[-1] for r in reps]}",
        )
    if not accept:
        return entry
    prefs: list[tuple[float, int, str]] = []
    for i, part in enumerate(accept.split(",")):
        media, *params = (p.strip() for p in part.split(";"))
        q = 1.0
        for p in params:
            if p.startswith("q="):
                try:
                    q = float(p[2:])
                except ValueError:
                    q = 0.0
        prefs.append((-q, i, media.lower()))
    for negq, _i, media in sorted(prefs):
        if negq == 0:
            break
        for rep in reps:
            major = rep["type"].split("/")[0]
            if media in (rep["type"], "*/*", f"{major}/*"):
                return rep
    return entry


_OUTPUT_RESPONSES: dict[int | str, dict[str, Any]] = {
    200: {
        "description": "The output file",
        "content": {
            "application/x-hdf5": {},
            "application/xml": {},
            "application/json": {},
            "text/csv": {},
            "image/png": {},
        },
    },
    206: {"description": "Partial content (Range)"},
    416: {"description": "Range not satisfiable"},
    **problem_responses(304, 400, 401, 404, 410, 422, 500),
}


@router.head(
    "/jobs/{jobID}/results/{outputID}", operation_id="head_output", responses=_OUTPUT_RESPONSES
)
@router.get(
    "/jobs/{jobID}/results/{outputID}", operation_id="get_output", responses=_OUTPUT_RESPONSES
)
def output(
    job: Job,
    outputID: str,
    accept: Annotated[str | None, Header()] = None,
    if_none_match: Annotated[str | None, Header()] = None,
    f: Annotated[str | None, Query(max_length=10, pattern="^[a-z0-9]+$")] = None,
) -> Response:
    """One output file. ``trajectory`` supports Range; all have a strong ETag (the sha256)."""
    known = STUDY_OUTPUTS if job.is_study else OUTPUTS
    if outputID not in known:
        raise Problem(404, "no-such-output", "No such output", f"outputs are {sorted(known)}")
    _ensure_successful(job)
    entry = (job.manifest or {}).get(outputID)
    if entry is None:
        raise Problem(404, "no-such-output", "No such output", f"{outputID!r} was not produced")
    rep = _negotiate(entry, accept, f)
    etag = f'"{rep["sha256"]}"'
    digest = base64.b64encode(bytes.fromhex(rep["sha256"])).decode()
    headers = {
        "ETag": etag,
        "Cache-Control": "private, max-age=0, must-revalidate",
        "Repr-Digest": f"sha-256=:{digest}:",
        "Vary": "Accept",
    }
    if etag_matches(if_none_match, etag):
        return Response(status_code=304, headers=headers)
    path = Path(job.result_dir or "") / rep["file"]
    if not path.is_file():
        raise Problem(410, "results-removed", "Results removed", f"{rep['file']} is gone")
    # the XDMF sidecar refers to the trajectory by the name it is served as
    name = served_name(job.id, rep["file"])
    return FileResponse(path, media_type=rep["type"], headers=headers, filename=name)
