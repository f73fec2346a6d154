"""Request and response documents (OGC API – Processes 1.0 shapes), for validation and OpenAPI."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

__all__ = [
    "ConformanceDoc",
    "ConvergeInputs",
    "ConvergeRequest",
    "ExecuteInputs",
    "ExecuteRequest",
    "JobList",
    "LandingPage",
    "Link",
    "ManifestEntry",
    "MemberList",
    "ProblemDoc",
    "ProcessList",
    "ProcessSummary",
    "StatusInfo",
    "SweepInputs",
    "SweepRequest",
]

Status = Literal["accepted", "running", "successful", "failed", "dismissed"]


class Link(BaseModel):
    href: str
    rel: str | None = None
    type: str | None = None
    title: str | None = None


class LandingPage(BaseModel):
    title: str
    description: str
    links: list[Link]


class ConformanceDoc(BaseModel):
    conformsTo: list[str]


class ProcessSummary(BaseModel):
    id: str
    title: str
    description: str
    version: str
    jobControlOptions: list[str]
    outputTransmission: list[str]
    links: list[Link]


class ProcessList(BaseModel):
    processes: list[ProcessSummary]
    links: list[Link]


class ExecuteInputs(BaseModel):
    model_config = ConfigDict(extra="forbid")
    case: dict[str, Any] = Field(description="A CEM case (schema: the process description)")


class ExecuteRequest(BaseModel):
    """``{"inputs": {"case": {...}}}``; ``outputs``/``response``/``subscriber`` are accepted
    for OGC compatibility: every output is always produced and transmitted by reference."""

    inputs: ExecuteInputs
    outputs: dict[str, Any] | None = None
    response: Literal["document", "raw"] | None = None
    subscriber: dict[str, Any] | None = None


class SweepInputs(BaseModel):
    model_config = ConfigDict(extra="forbid")
    case: dict[str, Any] = Field(description="The case every member starts from")
    grids: dict[str, list[Any]] = Field(
        description="field (a dotted path, as for `cem run --set`) -> its values; the sweep "
        "is the product of the grids"
    )
    set: list[str] = Field(
        default_factory=list, description="Overrides of every member, KEY=VALUE (as --set)"
    )


class SweepRequest(BaseModel):
    """``{"inputs": {"case", "grids", "set"}}``: ``cem sweep`` as an OGC process."""

    inputs: SweepInputs
    outputs: dict[str, Any] | None = None
    response: Literal["document", "raw"] | None = None
    subscriber: dict[str, Any] | None = None


class ConvergeInputs(BaseModel):
    model_config = ConfigDict(extra="forbid")
    case: dict[str, Any] = Field(description="The case to run at each rung")
    quantities: list[str] = Field(description="What to converge (docs/STUDIES.md)")
    tol: str | float = Field("1%", description="The error to reach: 1% or 0.01")
    rungs: int = Field(4, description="Rungs of the ladder, each half the last's dt")
    coarsest: float | None = Field(
        None, description="The first rung: dt_safety for dt auto, else dt [s]"
    )
    set: list[str] = Field(
        default_factory=list, description="Overrides of every rung, KEY=VALUE (as --set)"
    )


class ConvergeRequest(BaseModel):
    """``{"inputs": {"case", "quantities", "tol", ...}}``: ``cem converge`` as a process."""

    inputs: ConvergeInputs
    outputs: dict[str, Any] | None = None
    response: Literal["document", "raw"] | None = None
    subscriber: dict[str, Any] | None = None


class StatusInfo(BaseModel):
    jobID: str
    processID: str
    type: Literal["process"] = "process"
    status: Status
    message: str
    created: str
    started: str | None = None
    finished: str | None = None
    updated: str
    progress: int = Field(ge=0, le=100)
    attempt: int = Field(ge=0, description="Extension: the attempt now (or last) running")
    failure: str | None = Field(None, description="Extension: machine-readable failure cause")
    parentID: str | None = Field(None, description="Extension: a member's study job")
    member: int | None = Field(None, ge=0, description="Extension: a member's number")
    members: int | None = Field(None, ge=1, description="Extension: a study's member jobs")
    links: list[Link]


class MemberList(BaseModel):
    members: list[StatusInfo]


class JobList(BaseModel):
    jobs: list[StatusInfo]
    links: list[Link]


class ManifestEntry(BaseModel):
    href: str
    type: str
    size: int
    sha256: str
    alternates: list[dict[str, Any]] = []


class ProblemDoc(BaseModel):
    model_config = ConfigDict(extra="allow")
    type: str
    title: str
    status: int
    detail: str = ""
    instance: str = ""
