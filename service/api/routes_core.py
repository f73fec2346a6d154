"""Landing page, conformance, process list and description, health and readiness."""

from __future__ import annotations

import functools
import time
from typing import Any

from fastapi import APIRouter
from fastapi.responses import JSONResponse

from cem_service.api.deps import State
from cem_service.api.problems import Problem, problem_responses
from cem_service.api.schemas import ConformanceDoc, LandingPage, ProcessList
from cem_service.api.views import PROCESS_ID
from cem_service.outputs import OUTPUTS, STUDY_OUTPUTS
from cem_service.study_plans import CONVERGE, STUDIES, SWEEP

__all__ = ["CONFORMANCE", "process_description", "router"]

router = APIRouter()
_CONF = "http://www.opengis.net/spec/ogcapi-processes-1/1.0/conf/"
# oas30 is not claimed: FastAPI writes an OpenAPI 3.1 document.
CONFORMANCE = [
    _CONF + c for c in ("core", "ogc-process-description", "json", "job-list", "dismiss")
]
_REL = "http://www.opengis.net/def/rel/ogc/1.0/"


def _version() -> str:
    from cem_service import __version__

    return __version__


_TITLES = {
    PROCESS_ID: (
        "CEM simulation",
        "Run a Combined Element Method case (2-D bonded discs) and return the H5MD "
        "trajectory, its XDMF sidecar, the P-H curve, the break log and a summary.",
    ),
    SWEEP: (
        "CEM parameter sweep",
        "Run the product of grids over a case's fields (cem sweep), each member a job of "
        "its own, and return the table of the members' summary numbers (JSON and CSV), the "
        "overlay of their P-H curves and each member job with its links.",
    ),
    CONVERGE: (
        "CEM convergence in the time step",
        "Run a case at a ladder of time steps (cem converge), each rung a job of its own, "
        "and return the report: each quantity per rung, the observed order, a Richardson "
        "estimate with its band, each rung's cost and the cheapest setting under tol.",
    ),
}


def _summary(process_id: str = PROCESS_ID) -> dict[str, Any]:
    title, description = _TITLES[process_id]
    return {
        "id": process_id,
        "title": title,
        "description": description,
        "version": _version(),
        "jobControlOptions": ["async-execute", "dismiss"],
        "outputTransmission": ["reference"],
        "links": [
            {
                "href": f"/processes/{process_id}",
                "rel": "self",
                "type": "application/json",
                "title": "Process description",
            },
            {
                "href": f"/processes/{process_id}/execution",
                "rel": _REL + "execute",
                "title": "Execute endpoint",
            },
        ],
    }


def _outputs(table: dict[str, tuple[str, list[tuple[str, str]]]]) -> dict[str, Any]:
    return {
        name: {
            "title": title,
            "schema": {"type": "string", "contentMediaType": reps[0][1]},
            "formats": [{"mediaType": media} for _file, media in reps],
        }
        for name, (title, reps) in table.items()
    }


@functools.cache
def study_description(process_id: str) -> dict[str, Any]:
    """The description of a study process: its inputs' JSON Schema and its outputs."""
    from cem_service.api.schemas import ConvergeInputs, SweepInputs

    model = SweepInputs if process_id == SWEEP else ConvergeInputs
    schema = model.model_json_schema()
    wanted = ("table", "overlay") if process_id == SWEEP else ("report", "plot")
    outputs = {k: STUDY_OUTPUTS[k] for k in (*wanted, "members")}
    inputs = {
        name: {
            "title": name,
            "description": prop.get("description", ""),
            "minOccurs": 1 if name in schema.get("required", []) else 0,
            "maxOccurs": 1,
            "schema": {k: v for k, v in prop.items() if k != "description"},
        }
        for name, prop in schema["properties"].items()
    }
    return {**_summary(process_id), "inputs": inputs, "outputs": _outputs(outputs)}


@functools.cache
def process_description() -> dict[str, Any]:
    """The OGC process description; its input ``case`` carries the Case JSON Schema."""
    from cem_core import Case

    schema = Case.model_json_schema(ref_template="#/inputs/case/schema/$defs/{model}")
    outputs = _outputs(OUTPUTS)
    return {
        **_summary(),
        "inputs": {
            "case": {
                "title": "CEM case",
                "minOccurs": 1,
                "maxOccurs": 1,
                "description": "The case, as accepted by 'cem run'.",
                "schema": schema,
            }
        },
        "outputs": outputs,
    }


@router.get("/", response_model=LandingPage, tags=["core"], response_model_exclude_none=True)
def landing() -> dict[str, Any]:
    """The landing page, with links to the API definition, conformance, processes and jobs."""
    return {
        "title": "cem job service",
        "description": "OGC API - Processes - Part 1: Core 1.0 service running CEM cases.",
        "links": [
            {"href": "/", "rel": "self", "type": "application/json", "title": "This document"},
            {
                "href": "/openapi.json",
                "rel": "service-desc",
                "type": "application/vnd.oai.openapi+json;version=3.1",
                "title": "API definition",
            },
            {"href": "/docs", "rel": "service-doc", "type": "text/html", "title": "API docs"},
            {
                "href": "/conformance",
                "rel": "http://www.opengis.net/def/rel/ogc/1.0/conformance",
                "type": "application/json",
                "title": "Conformance classes",
            },
            {
                "href": "/processes",
                "rel": _REL + "processes",
                "type": "application/json",
                "title": "Processes",
            },
            {
                "href": "/jobs",
                "rel": _REL + "job-list",
                "type": "application/json",
                "title": "Jobs",
            },
        ],
    }


@router.get("/conformance", response_model=ConformanceDoc, tags=["core"])
def conformance() -> dict[str, Any]:
    return {"conformsTo": CONFORMANCE}


@router.get(
    "/processes", response_model=ProcessList, tags=["processes"], response_model_exclude_none=True
)
def processes() -> dict[str, Any]:
    return {
        "processes": [_summary(p) for p in (PROCESS_ID, *STUDIES)],
        "links": [{"href": "/processes", "rel": "self", "type": "application/json"}],
    }


@router.get("/processes/{processID}", tags=["processes"], responses=problem_responses(404))
def process(processID: str) -> JSONResponse:
    """The process description (inputs and outputs as JSON Schema)."""
    if processID in STUDIES:
        return JSONResponse(study_description(processID))
    if processID != PROCESS_ID:
        raise Problem(
            404,
            "no-such-process",
            "No such process",
            f"the processes are {[PROCESS_ID, *STUDIES]}",
        )
    return JSONResponse(process_description())


@router.get("/health", tags=["operations"])
def health() -> dict[str, str]:
    """Liveness: the process answers."""
    return {"status": "ok"}


@router.get("/ready", tags=["operations"], responses=problem_responses(503))
def ready(state: State) -> dict[str, Any]:
    """Readiness: the job table answers and the supervisor loop ticked recently. While
    kernels compile (the background primer, or jobs' own), ``status`` is ``warming`` and
    ``warming`` says how far: jobs are accepted and run meanwhile."""
    sup = state.supervisor
    state.store.db.read().execute("SELECT 1").fetchone()
    age = time.time() - sup.last_tick if sup.last_tick else float("inf")
    if not sup.alive() or age > max(5.0, 20 * state.settings.poll_s):
        raise Problem(
            503,
            "not-ready",
            "Not ready",
            f"supervisor alive={sup.alive()}, last tick {age:.1f} s ago",
            headers={"Retry-After": "1"},
        )
    # a Dask executor counts its cluster's workers; the local one runs settings.workers
    workers = getattr(sup.executor, "workers", state.settings.workers)
    warming = sup.warming()
    body = {
        "status": "warming" if warming else "ready",
        "executor": state.settings.executor,
        "workers": workers,
        "running": len(sup.running),
        "supervisor_error": sup.last_error,
    }
    return {**body, "warming": warming} if warming else body
