"""Records and errors of the job table (see :mod:`cem_service.store`)."""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass
from typing import Any

__all__ = [
    "ACTIVE",
    "TERMINAL",
    "Claim",
    "IdempotencyConflict",
    "JobRecord",
    "TooManyActiveJobs",
    "record",
    "strip_paths",
]

ACTIVE = ("accepted", "running")
TERMINAL = ("successful", "failed", "dismissed")
_ABSOLUTE_PATH = re.compile(r"(?<![\w./~:-])/[^\s'\"`,;:()\[\]{}<>]+")


class IdempotencyConflict(Exception):
    """The Idempotency-Key was already used with a different request body."""


class TooManyActiveJobs(Exception):
    """The owner already has ``limit`` accepted or running jobs."""

    def __init__(self, limit: int) -> None:
        self.limit = limit
        super().__init__(f"at most {limit} accepted or running jobs per owner")


@dataclass(frozen=True)
class JobRecord:
    id: str
    owner: str
    process_id: str
    status: str
    created: float
    started: float | None
    finished: float | None
    updated: float
    progress: int
    message: str
    failure: str | None
    attempt: int
    crashes: int
    version: int
    manifest: dict[str, Any] | None
    result_dir: str | None
    case: dict[str, Any]
    cost: dict[str, Any]
    parent: str | None = None  # a member's study job
    member: int | None = None  # a member's index in its study
    members: int | None = None  # a study's count of member jobs

    @property
    def is_study(self) -> bool:
        return self.members is not None


@dataclass(frozen=True)
class Claim:
    job_id: str
    attempt: int
    case: dict[str, Any]


def record(row: Any) -> JobRecord:
    """A ``jobs`` row as a :class:`JobRecord`."""
    return JobRecord(
        id=row["id"],
        owner=row["owner"],
        process_id=row["process_id"],
        status=row["status"],
        created=row["created"],
        started=row["started"],
        finished=row["finished"],
        updated=row["updated"],
        progress=row["progress"],
        message=row["message"],
        failure=row["failure"],
        attempt=row["attempt"],
        crashes=row["crashes"],
        version=row["version"],
        manifest=json.loads(row["manifest_json"]) if row["manifest_json"] else None,
        result_dir=row["result_dir"],
        case=json.loads(row["case_json"]),
        cost=json.loads(row["cost_json"]),
        parent=row["parent"],
        member=row["member"],
        members=row["members"],
    )


def strip_paths(text: str) -> str:
    """``text`` with each path of this host reduced to its last name ("/srv/cem/work/x.1/
    progress" → "progress"): failure messages are shown to callers, the server's layout is
    not. A path counts when its first name is a directory of ``/``, so the HDF5 names of a
    result file ("/particles/all") and units ("m/s") stay as they are."""

    def short(match: re.Match[str]) -> str:
        path = match.group(0)
        top = path[1:].split("/", 1)[0]
        if not top or not os.path.isdir("/" + top):
            return path
        return path.rstrip("/").rsplit("/", 1)[-1] or path

    return _ABSOLUTE_PATH.sub(short, text)
