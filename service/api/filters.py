"""The job-list filters of OGC API - Processes - Part 1 (``datetime``, ``minDuration``,
``maxDuration``) and the page they select.

``datetime`` (an RFC 3339 instant, or an interval ``start/end`` with ``..`` or nothing for an
open end) selects jobs by their ``created`` time, compared at the milliseconds that
statusInfo shows. The duration of a running job is now minus ``started``, of a finished one
``finished`` minus ``started``; with a duration filter, jobs that never started (and, unless
``status`` says otherwise, accepted ones) are left out.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta

from cem_service.api.problems import Problem
from cem_service.store import JobRecord, JobStore

__all__ = ["JobFilter", "filtered_page", "parse_datetime"]

SCAN_MAX = 5000  # jobs read for one page; beyond it the page ends early, with a next link
_BATCH = 200


def _bad(detail: str) -> Problem:
    return Problem(
        400,
        "invalid-parameter",
        "Invalid parameter",
        detail,
        errors=[{"field": "query.datetime", "message": detail}],
    )


_EPOCH = datetime(1970, 1, 1, tzinfo=UTC)
_MS = timedelta(milliseconds=1)


def _instant(text: str) -> int:
    """The RFC 3339 date-time ``text`` in whole milliseconds since the epoch (exact)."""
    try:
        t = datetime.fromisoformat(text.strip())
    except ValueError:
        raise _bad(f"{text!r} is not an RFC 3339 date-time") from None
    if t.tzinfo is None:
        raise _bad(f"{text!r} has no time zone: add Z or an offset (RFC 3339)")
    return (t - _EPOCH) // _MS


def parse_datetime(text: str) -> tuple[float, float]:
    """(earliest, latest) ``created`` [ms since the epoch] selected by ``datetime``."""
    if "/" not in text:
        t = _instant(text)
        return t, t
    start, _, end = text.partition("/")
    if start.strip() in ("", "..") and end.strip() in ("", ".."):
        raise _bad("an interval needs at least one end")
    lo = -math.inf if start.strip() in ("", "..") else _instant(start)
    hi = math.inf if end.strip() in ("", "..") else _instant(end)
    if lo > hi:
        raise _bad(f"the interval {text!r} ends before it starts")
    return lo, hi


def _shown_ms(t: float) -> int:
    """A time as statusInfo shows it (:func:`cem_service.api.views.iso`): whole
    milliseconds since the epoch."""
    return (datetime.fromtimestamp(t, UTC) - _EPOCH) // _MS


@dataclass(frozen=True)
class JobFilter:
    created: tuple[float, float] = (-math.inf, math.inf)  # [ms since the epoch]
    duration: tuple[float, float] | None = None  # [s]; None: not filtered
    statuses: tuple[str, ...] = ()

    def matches(self, job: JobRecord, now: float) -> bool:
        if not self.created[0] <= _shown_ms(job.created) <= self.created[1]:
            return False
        if self.duration is None:
            return True
        if job.started is None or (not self.statuses and job.status == "accepted"):
            return False
        end = job.finished if job.finished is not None else now
        return self.duration[0] <= end - job.started <= self.duration[1]


def filtered_page(
    store: JobStore,
    owner: str,
    job_filter: JobFilter,
    process_ids: list[str] | None,
    limit: int,
    after: tuple[float, str] | None,
) -> tuple[list[JobRecord], tuple[float, str] | None]:
    """Up to ``limit`` of the owner's jobs after the cursor ``after`` that match, newest
    first, and the cursor of the next page (None when there is none). Jobs are read in
    batches and stop at the start of the ``datetime`` interval or after :data:`SCAN_MAX`."""
    now = time.time()
    found: list[JobRecord] = []
    cursor = after
    scanned = 0
    while scanned < SCAN_MAX:
        batch = store.list_jobs(
            owner=owner,
            statuses=list(job_filter.statuses) or None,
            process_ids=process_ids,
            limit=_BATCH,
            after=cursor,
        )
        for job in batch:
            scanned += 1
            if _shown_ms(job.created) < job_filter.created[0]:  # older ones cannot match
                return found, None
            if job_filter.matches(job, now):
                if len(found) == limit:  # one more exists: the page is full
                    return found, (found[-1].created, found[-1].id)
                found.append(job)
            cursor = (job.created, job.id)
        if len(batch) < _BATCH:
            return found, None
    return found, cursor
