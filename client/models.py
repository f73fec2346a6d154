"""Typed answers of the CEM job service (OGC API – Processes – Part 1: Core 1.0).

The field names on the wire are the OGC ones (``jobID``, ``processID``); the Python names are
snake_case. Unknown members are kept (``extra="allow"``) so that a newer server does not break
an older client; ``tests/client`` checks :class:`Job` against the server's OpenAPI document.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime
from enum import StrEnum
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

__all__ = [
    "FieldError",
    "Job",
    "JobList",
    "JobStatus",
    "Link",
    "OutputRef",
    "PHCurve",
    "Peak",
    "Problem",
    "Representation",
    "StatusInfo",
    "StudyResult",
]


class _Model(BaseModel):
    model_config = ConfigDict(extra="allow", populate_by_name=True, frozen=True)


class JobStatus(StrEnum):
    """OGC status codes. ``successful``, ``failed`` and ``dismissed`` are terminal."""

    ACCEPTED = "accepted"
    RUNNING = "running"
    SUCCESSFUL = "successful"
    FAILED = "failed"
    DISMISSED = "dismissed"

    @property
    def terminal(self) -> bool:
        return self in (JobStatus.SUCCESSFUL, JobStatus.FAILED, JobStatus.DISMISSED)


class Link(_Model):
    href: str
    rel: str | None = None
    type: str | None = None
    title: str | None = None
    hreflang: str | None = None


class Job(_Model):
    """A job's statusInfo. ``progress`` is an integer percentage (0–100)."""

    job_id: str = Field(alias="jobID")
    status: JobStatus
    type: str = "process"
    process_id: str | None = Field(default=None, alias="processID")
    message: str | None = None
    created: datetime | None = None
    started: datetime | None = None
    finished: datetime | None = None
    updated: datetime | None = None
    progress: int | None = Field(default=None, ge=0, le=100)
    links: list[Link] = Field(default_factory=list)
    # extensions of the cem service (not OGC): the attempt running now (or last), and the
    # machine-readable failure cause of a failed job (``unstable_time_step``, ``worker_lost``)
    attempt: int | None = Field(default=None, ge=0)
    failure: str | None = None
    # a study (cem-sweep, cem-converge): its count of member jobs; a member: its study and
    # its number there
    members: int | None = Field(default=None, ge=1)
    parent_id: str | None = Field(default=None, alias="parentID")
    member: int | None = Field(default=None, ge=0)

    @property
    def done(self) -> bool:
        """True once the job is in a terminal state."""
        return self.status.terminal


StatusInfo = Job  # the OGC schema name


class JobList(_Model):
    """One page of ``GET /jobs``; ``next`` is the href of the following page, if any."""

    jobs: list[Job]
    links: list[Link] = Field(default_factory=list)

    @property
    def next(self) -> str | None:
        return next((link.href for link in self.links if link.rel == "next"), None)


class Representation(_Model):
    """Another representation of an output (e.g. CSV of the JSON P–H curve)."""

    type: str
    size: int | None = Field(default=None, ge=0)
    sha256: str | None = None


class OutputRef(_Model):
    """One entry of the results manifest: where an output is, its media type, size and hash
    (of the default representation), and its ``alternates`` (ask with ``Accept``)."""

    href: str
    type: str | None = None
    size: int | None = Field(default=None, ge=0)
    sha256: str | None = None
    alternates: list[Representation] = Field(default_factory=list)


class FieldError(_Model):
    field: str
    message: str


class Problem(_Model):
    """An RFC 9457 problem document. ``errors`` lists invalid fields on a 422."""

    type: str = "about:blank"
    title: str | None = None
    status: int | None = None
    detail: str | None = None
    instance: str | None = None
    errors: list[FieldError] | None = None


@dataclass(frozen=True)
class Peak:
    """The peak of the P–H curve: ``load`` [dyn/cm] reached at ``height`` [cm] and ``time``
    [s]."""

    load: float
    height: float
    time: float | None = None


def _array(values: list[Any] | None) -> np.ndarray | None:
    """A JSON list as floats (null -> nan), or None for an absent list or one of nulls."""
    if values is None or all(v is None for v in values):
        return None
    return np.array([np.nan if v is None else v for v in values], dtype=float)


@dataclass(frozen=True)
class PHCurve:
    """Load ``load`` [units["load"], dyn/cm: per unit depth] against specimen height
    ``height`` [units["height"], cm], sampled at ``time`` [s] when the server sends it; for
    a specimen test also ``stress`` [dyn/cm^2] and ``strain`` [-], over ``specimen`` (width,
    height [cm]), and ``strength`` (ucs, e50 [dyn/cm^2], strain_at_peak, peak_reached)."""

    height: np.ndarray
    load: np.ndarray
    units: dict[str, str] = field(default_factory=lambda: {"height": "cm", "load": "dyn/cm"})
    peak: Peak | None = None
    time: np.ndarray | None = None
    strain: np.ndarray | None = None
    stress: np.ndarray | None = None
    specimen: dict[str, float] | None = None
    strength: dict[str, Any] | None = None

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> PHCurve:
        peak = doc.get("peak")
        return cls(
            height=np.asarray(doc["height"], dtype=float),
            load=np.asarray(doc["load"], dtype=float),
            units=dict(doc.get("units") or {"height": "cm", "load": "dyn/cm"}),
            time=None if doc.get("time") is None else np.asarray(doc["time"], dtype=float),
            strain=_array(doc.get("strain")),
            stress=_array(doc.get("stress")),
            specimen=doc.get("specimen"),
            strength=doc.get("strength"),
            peak=Peak(
                load=float(peak["load"]),
                height=float(peak["height"]),
                time=None if peak.get("time") is None else float(peak["time"]),
            )
            if peak
            else None,
        )


@dataclass(frozen=True)
class StudyResult:
    """A finished study: its job and its result document, the table of ``cem sweep``
    (``sweep.json``) or the report of ``cem converge --json``."""

    job: Job
    result: dict[str, Any]
