"""The studies as OGC processes: ``cem-sweep`` and ``cem-converge`` (execute), and a study's
member jobs. Admission (:mod:`cem_service.study_plans`) checks and prices every member
before anything is committed; the parent and its members are then committed together."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Header, Request
from fastapi.responses import JSONResponse

from cem_service.admission import QuotaExceeded, request_hash
from cem_service.api.deps import Owner, State
from cem_service.api.problems import Problem, problem_responses
from cem_service.api.routes_jobs import Job, invalid_input, over_quota, submit_problems, submitted
from cem_service.api.schemas import ConvergeRequest, MemberList, StatusInfo, SweepRequest
from cem_service.api.views import status_info
from cem_service.study_plans import CONVERGE, SWEEP, plan_study

__all__ = ["router"]

router = APIRouter(tags=["studies"])


@dataclass(frozen=True)
class Submission:
    """What every execute request brings besides its body."""

    request: Request
    state: Any
    owner: str
    idempotency_key: str | None
    prefer: str | None


def submission(
    request: Request,
    state: State,
    owner: Owner,
    idempotency_key: Annotated[str | None, Header(max_length=255)] = None,
    prefer: Annotated[str | None, Header(max_length=1000)] = None,
) -> Submission:
    return Submission(request, state, owner, idempotency_key, prefer)


Submitted = Annotated[Submission, Depends(submission)]


def _execute(process_id: str, body: SweepRequest | ConvergeRequest, sub: Submission) -> Any:
    from cem_core.errors import CaseError

    inputs = body.inputs.model_dump(mode="json")
    settings = sub.state.settings
    try:
        plan = plan_study(process_id, inputs, settings)
    except CaseError as exc:
        raise invalid_input(exc, title="Invalid study") from exc
    except QuotaExceeded as exc:
        raise over_quota(exc) from exc
    with submit_problems(sub.state, sub.idempotency_key):
        job, created = sub.state.store.submit_study(
            owner=sub.owner,
            process_id=process_id,
            inputs=inputs,
            members=plan.members,
            request_hash=request_hash(body.model_dump(mode="json")),
            idem_key=sub.idempotency_key,
            max_active=settings.max_active_jobs_per_owner,
            cost=plan.cost,
        )
    return submitted(sub.request, sub.state, job, created, sub.prefer)


def _execution(process_id: str) -> Any:
    """The route decorator of a study's execute endpoint."""
    return router.post(
        f"/processes/{process_id}/execution",
        status_code=201,
        response_model=StatusInfo,
        responses=problem_responses(400, 401, 413, 422, 429),
    )


@_execution(SWEEP)
def execute_sweep(body: SweepRequest, sub: Submitted) -> JSONResponse:
    """``cem sweep`` on the server: the product of the grids over the case, each member a
    job of its own, owned by this one (its progress counts the ended members)."""
    return _execute(SWEEP, body, sub)


@_execution(CONVERGE)
def execute_converge(body: ConvergeRequest, sub: Submitted) -> JSONResponse:
    """``cem converge`` on the server: each rung of the ladders a member job; the result is
    the report of ``cem converge --json``."""
    return _execute(CONVERGE, body, sub)


@router.get(
    "/jobs/{jobID}/members", response_model=MemberList, responses=problem_responses(401, 404)
)
def members(job: Job, state: State) -> dict[str, Any]:
    """A study's member jobs in member order (statusInfo each, with ``member``)."""
    if not job.is_study:
        raise Problem(404, "no-such-job", "Not a study", f"job {job.id} has no members")
    return {"members": [status_info(m) for m in state.store.members_of(job.id)]}
