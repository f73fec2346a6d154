"""The durable job table: submit, list, dismiss, claim, heartbeat, finish, reap.

It knows nothing of HTTP. Every transition is one ``BEGIN IMMEDIATE`` transaction, and every
write made on behalf of a worker is *fenced*: it names ``(job_id, attempt, worker)`` and
changes nothing unless the job is still ``running`` under exactly that attempt and lease.
A stale writer (a worker whose lease expired and whose job was handed to attempt n+1)
therefore cannot overwrite anything.

    accepted ──claim──▶ running ──finish_success──▶ successful
       ▲                  │ ├──finish_failure────▶ failed
       │ release / lost   │ └──lost (crashes = max_attempts)──▶ failed (worker_lost)
       └──────────────────┘
    accepted | running ──dismiss──▶ dismissed   (still visible: GET shows it dismissed)
    successful | failed | dismissed ──dismiss──▶ removed (GET answers 404 from then on)

A study (``cem-sweep``, ``cem-converge``) is a parent job committed with all its member
jobs in one transaction (:meth:`JobStore.submit_study`). The members are ordinary jobs that
name their parent; the parent itself is never claimed by an executor: it turns ``running``
when a member starts, counts finished members as its progress, and is finished by the
supervisor once every member has ended (:mod:`cem_service.studies`). Dismissing the parent
dismisses (or removes) its members with it.
"""

from __future__ import annotations

import json
import time
import uuid
from typing import Any

from cem_service.db import Database
from cem_service.records import (
    ACTIVE,
    TERMINAL,
    Claim,
    IdempotencyConflict,
    JobRecord,
    TooManyActiveJobs,
    strip_paths,
)
from cem_service.records import record as _record

__all__ = [
    "ACTIVE",
    "TERMINAL",
    "Claim",
    "IdempotencyConflict",
    "JobRecord",
    "JobStore",
    "TooManyActiveJobs",
]

# Each owner's oldest ready job; owners with fewer running jobs first, then the owner served
# least recently (owner_turns), then the oldest job. A claim takes the first row.
_NEXT_JOB = """
WITH ready AS (
    SELECT id, owner, attempt, case_json, created,
           ROW_NUMBER() OVER (PARTITION BY owner ORDER BY created, id) AS nth
    FROM jobs WHERE status = 'accepted' AND members IS NULL
        AND (not_before IS NULL OR not_before <= ?)
), busy AS (
    SELECT owner, COUNT(*) AS n FROM jobs WHERE status = 'running' AND members IS NULL
    GROUP BY owner
)
SELECT r.id, r.owner, r.attempt, r.case_json FROM ready r
LEFT JOIN busy b ON b.owner = r.owner
LEFT JOIN owner_turns t ON t.owner = r.owner
WHERE r.nth = 1
ORDER BY COALESCE(b.n, 0), COALESCE(t.last_claim, 0), r.created, r.id
LIMIT 1
"""

_ACTIVE_COUNT = (
    "SELECT COUNT(*) FROM jobs WHERE owner = ? AND status IN ('accepted','running')"
    " AND parent IS NULL"
)

# each accepted or running study: how many of its members ended, started, and the first start
_STUDY_TALLY = """
SELECT p.id, p.status, p.progress, p.members, p.attempt,
       SUM(m.status IN ('successful', 'failed', 'dismissed')) AS ended,
       SUM(m.started IS NOT NULL) AS started, MIN(m.started) AS first_start
FROM jobs p JOIN jobs m ON m.parent = p.id
WHERE p.status IN ('accepted', 'running') AND p.members IS NOT NULL
GROUP BY p.id
"""


def _insert(conn: Any, **columns: Any) -> None:
    """Insert one ``jobs`` row of ``columns`` (status ``accepted``, updated = created)."""
    columns = {"status": "accepted", "updated": columns["created"], **columns}
    marks = ", ".join("?" * len(columns))
    conn.execute(
        f"INSERT INTO jobs ({', '.join(columns)}) VALUES ({marks})", list(columns.values())
    )


class JobStore:
    """Keyword-only operations on the job table."""

    def __init__(self, db: Database) -> None:
        self.db = db

    # ---- API side -------------------------------------------------------------------
    def submit(
        self,
        *,
        owner: str,
        process_id: str,
        case: dict[str, Any],
        request_hash: str,
        idem_key: str | None,
        max_active: int,
        cost: dict[str, Any] | None = None,
    ) -> tuple[JobRecord, bool]:
        """Commit a new accepted job; returns ``(job, created)``.

        A replay of ``idem_key`` with the same ``request_hash`` returns the first job and
        ``created=False``; with another hash it raises :class:`IdempotencyConflict`.
        """
        row = {"process_id": process_id, "case_json": json.dumps(case), "cost": cost}
        return self._submit(owner, request_hash, idem_key, max_active, row, [])

    def submit_study(
        self,
        *,
        owner: str,
        process_id: str,
        inputs: dict[str, Any],
        members: list[tuple[int, dict[str, Any], dict[str, Any]]],
        request_hash: str,
        idem_key: str | None,
        max_active: int,
        cost: dict[str, Any],
    ) -> tuple[JobRecord, bool]:
        """Commit a study and its members, ``(number, case, cost)`` each, in the order they
        are to run (each queued before the next); returns ``(parent, created)`` as
        :meth:`submit` does. A study counts as one job against ``max_active``."""
        row = {
            "process_id": process_id,
            "case_json": json.dumps(inputs),
            "cost": cost,
            "members": len(members),
        }
        return self._submit(owner, request_hash, idem_key, max_active, row, members)

    def _submit(
        self,
        owner: str,
        request_hash: str,
        idem_key: str | None,
        max_active: int,
        row: dict[str, Any],
        members: list[tuple[int, dict[str, Any], dict[str, Any]]],
    ) -> tuple[JobRecord, bool]:
        now = time.time()
        with self.db.write() as conn:
            if idem_key is not None:
                found = conn.execute(
                    "SELECT * FROM jobs WHERE owner = ? AND idem_key = ?", (owner, idem_key)
                ).fetchone()
                if found is not None:
                    if found["request_hash"] != request_hash:
                        raise IdempotencyConflict(idem_key)
                    return _record(found), False
            (active,) = conn.execute(_ACTIVE_COUNT, (owner,)).fetchone()
            if active >= max_active:
                raise TooManyActiveJobs(max_active)
            job_id = str(uuid.uuid4())
            cost = row.pop("cost")
            _insert(
                conn,
                id=job_id,
                owner=owner,
                request_hash=request_hash,
                idem_key=idem_key,
                cost_json=json.dumps(cost or {}),
                created=now,
                **row,
            )
            for k, (number, case, member_cost) in enumerate(members):
                # created a microsecond apart: the queue (oldest first) keeps the study's order
                _insert(
                    conn,
                    id=str(uuid.uuid4()),
                    owner=owner,
                    process_id="cem-simulation",
                    case_json=json.dumps(case),
                    request_hash="",
                    cost_json=json.dumps(member_cost),
                    created=now + 1e-6 * (k + 1),
                    parent=job_id,
                    member=number,
                )
            found = conn.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return _record(found), True

    def members_of(self, parent: str) -> list[JobRecord]:
        """A study's member jobs in member order (removed ones too: a study reports every
        member)."""
        rows = (
            self.db.read()
            .execute("SELECT * FROM jobs WHERE parent = ? ORDER BY member", (parent,))
            .fetchall()
        )
        return [_record(r) for r in rows]

    def studies(self) -> list[dict[str, Any]]:
        """Every accepted or running study with its members' tally: ``{id, status,
        progress, members, attempt, ended, started, first_start}``."""
        rows = self.db.read().execute(_STUDY_TALLY).fetchall()
        return [dict(r) for r in rows]

    def study_progress(
        self, *, job_id: str, progress: int, started: float | None, message: str
    ) -> None:
        """A study's progress, and ``running`` once a member started (when it started)."""
        now = time.time()
        with self.db.write() as conn:
            conn.execute(
                "UPDATE jobs SET progress = ?, message = ?, status = CASE WHEN ? IS NULL"
                " THEN status ELSE 'running' END, started = COALESCE(started, ?),"
                " updated = ?, version = version + 1"
                " WHERE id = ? AND status IN ('accepted', 'running') AND members IS NOT NULL",
                (min(progress, 99), message, started, started, now, job_id),
            )

    def begin_study_finish(self, *, job_id: str, worker: str) -> int | None:
        """Take a study whose members all ended for finishing: a new attempt under
        ``worker``, which :meth:`finish` then fences on. None if it is no longer active."""
        now = time.time()
        with self.db.write() as conn:
            cur = conn.execute(
                "UPDATE jobs SET attempt = attempt + 1, lease_owner = ?, updated = ?,"
                " status = 'running', started = COALESCE(started, ?), progress = 99,"
                " message = 'every member ended: writing the results', version = version + 1"
                " WHERE id = ? AND status IN ('accepted', 'running') AND members IS NOT NULL",
                (worker, now, now, job_id),
            )
            if cur.rowcount != 1:
                return None
            (attempt,) = conn.execute("SELECT attempt FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return int(attempt)

    def note_ran_on(self, *, job_id: str, attempt: int, ran_on: str) -> None:
        """Where an attempt ran (a Dask worker's address)."""
        with self.db.write() as conn:
            conn.execute(
                "UPDATE attempts SET ran_on = ? WHERE job_id = ? AND attempt = ?",
                (ran_on, job_id, attempt),
            )

    def get(self, job_id: str, *, owner: str | None = None) -> JobRecord | None:
        """The job, or None if it does not exist, was removed or belongs to another owner."""
        row = (
            self.db.read()
            .execute("SELECT * FROM jobs WHERE id = ? AND removed IS NULL", (job_id,))
            .fetchone()
        )
        if row is None or (owner is not None and row["owner"] != owner):
            return None
        return _record(row)

    def list_jobs(
        self,
        *,
        owner: str | None,
        statuses: list[str] | None = None,
        process_ids: list[str] | None = None,
        limit: int = 10,
        after: tuple[float, str] | None = None,
    ) -> list[JobRecord]:
        """Jobs newest first, a study's members left out (they are listed under their
        parent); ``after`` is (created, id) of the last job of the previous page."""
        where: list[str] = ["removed IS NULL", "parent IS NULL"]
        args: list[Any] = []
        if owner is not None:
            where.append("owner = ?")
            args.append(owner)
        if statuses:
            where.append(f"status IN ({','.join('?' * len(statuses))})")
            args += statuses
        if process_ids:
            where.append(f"process_id IN ({','.join('?' * len(process_ids))})")
            args += process_ids
        if after is not None:
            where.append("(created < ? OR (created = ? AND id < ?))")
            args += [after[0], after[0], after[1]]
        sql = "SELECT * FROM jobs WHERE " + " AND ".join(where)
        sql += " ORDER BY created DESC, id DESC LIMIT ?"
        rows = self.db.read().execute(sql, [*args, limit]).fetchall()
        return [_record(r) for r in rows]

    def dismiss(self, job_id: str, *, owner: str | None) -> tuple[JobRecord, str] | None:
        """OGC dismiss; returns ``(job, previous_status)``, or None if unknown.

        An accepted or running job becomes ``dismissed`` (a running job's supervisor sees its
        next check refused and stops the worker). A job already in a terminal state is
        removed: it answers 404 from then on, and its Idempotency-Key may be used again.
        """
        now = time.time()
        with self.db.write() as conn:
            row = conn.execute(
                "SELECT * FROM jobs WHERE id = ? AND removed IS NULL", (job_id,)
            ).fetchone()
            if row is None or (owner is not None and row["owner"] != owner):
                return None
            previous = row["status"]
            self._dismiss_row(conn, job_id, previous, now, "by request")
            if row["members"] is not None:
                # a study's members go with it: its active ones are dismissed, and when the
                # study itself is removed, every member is removed too
                for m in conn.execute(
                    "SELECT id, status FROM jobs WHERE parent = ? AND removed IS NULL", (job_id,)
                ).fetchall():
                    if previous in ACTIVE and m["status"] not in ACTIVE:
                        continue  # an ended member stays as it ended, in the study's table
                    status = m["status"] if previous in ACTIVE else "dismissed"
                    self._dismiss_row(conn, m["id"], status, now, "with its study")
            row = conn.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return _record(row), previous

    @staticmethod
    def _dismiss_row(conn: Any, job_id: str, status: str, now: float, why: str) -> None:
        """An accepted or running job becomes dismissed; an ended one is removed."""
        if status in ACTIVE:
            conn.execute(
                "UPDATE jobs SET status = 'dismissed', finished = ?, updated = ?,"
                " message = ?, version = version + 1 WHERE id = ?",
                (now, now, f"dismissed {why} (was {status})", job_id),
            )
        else:
            conn.execute(
                "UPDATE jobs SET status = 'dismissed', removed = ?, idem_key = NULL,"
                " updated = ?, version = version + 1 WHERE id = ?",
                (now, now, job_id),
            )

    def active_count(self, *, owner: str) -> int:
        (n,) = self.db.read().execute(_ACTIVE_COUNT, (owner,)).fetchone()
        return int(n)

    # ---- supervisor side ----------------------------------------------------------------
    def claim(self, *, worker: str, lease_s: float) -> Claim | None:
        """Take the next accepted job under a new lease and a new attempt number.

        Fair share between owners: the oldest ready job of the owner with the fewest running
        jobs, ties going to the owner served least recently, so one owner's backlog cannot
        hold back another owner's job."""
        now = time.time()
        with self.db.write() as conn:
            row = conn.execute(_NEXT_JOB, (now,)).fetchone()
            if row is None:
                return None
            attempt = row["attempt"] + 1
            conn.execute(
                "UPDATE jobs SET status = 'running', attempt = ?, lease_owner = ?,"
                " lease_expires = ?, started = COALESCE(started, ?), updated = ?,"
                " message = ?, version = version + 1 WHERE id = ?",
                (
                    attempt,
                    worker,
                    now + lease_s,
                    now,
                    now,
                    f"running (attempt {attempt})",
                    row["id"],
                ),
            )
            conn.execute(
                "INSERT INTO attempts (job_id, attempt, worker, started) VALUES (?, ?, ?, ?)",
                (row["id"], attempt, worker, now),
            )
            conn.execute(
                "INSERT INTO owner_turns (owner, last_claim) VALUES (?, ?)"
                " ON CONFLICT (owner) DO UPDATE SET last_claim = excluded.last_claim",
                (row["owner"], now),
            )
        return Claim(job_id=row["id"], attempt=attempt, case=json.loads(row["case_json"]))

    def heartbeat(
        self,
        *,
        job_id: str,
        attempt: int,
        worker: str,
        lease_s: float,
        progress: int | None,
        message: str | None = None,
    ) -> bool:
        """Renew the lease (and record progress and a new status message). False: the lease
        is lost or the job ended."""
        now = time.time()
        changed = "(COALESCE(?, progress) != progress OR COALESCE(?, message) != message)"
        with self.db.write() as conn:
            cur = conn.execute(
                f"UPDATE jobs SET lease_expires = ?, version = version + {changed},"
                f" updated = CASE WHEN {changed} THEN ? ELSE updated END,"
                " progress = COALESCE(?, progress), message = COALESCE(?, message)"
                " WHERE id = ? AND attempt = ? AND lease_owner = ? AND status = 'running'",
                (
                    now + lease_s,
                    progress,
                    message,
                    progress,
                    message,
                    now,
                    progress,
                    message,
                    job_id,
                    attempt,
                    worker,
                ),
            )
        return cur.rowcount == 1

    def finish(
        self,
        *,
        job_id: str,
        attempt: int,
        worker: str,
        status: str,
        message: str,
        failure: str | None = None,
        manifest: dict[str, Any] | None = None,
        result_dir: str | None = None,
    ) -> bool:
        """Fenced move to ``successful`` or ``failed``. False if this attempt no longer owns it."""
        assert status in ("successful", "failed")
        now = time.time()
        message = strip_paths(message)
        with self.db.write() as conn:
            cur = conn.execute(
                "UPDATE jobs SET status = ?, message = ?, failure = ?, manifest_json = ?,"
                " result_dir = ?, finished = ?, updated = ?, lease_owner = NULL,"
                " lease_expires = NULL, progress = CASE WHEN ? = 'successful' THEN 100"
                " ELSE progress END, version = version + 1"
                " WHERE id = ? AND attempt = ? AND lease_owner = ? AND status = 'running'",
                (
                    status,
                    message,
                    failure,
                    json.dumps(manifest) if manifest else None,
                    result_dir,
                    now,
                    now,
                    status,
                    job_id,
                    attempt,
                    worker,
                ),
            )
            self._end_attempt(conn, job_id, attempt, status, message, now)
        return cur.rowcount == 1

    def lost(
        self,
        *,
        job_id: str,
        attempt: int,
        worker: str | None,
        detail: str,
        max_attempts: int,
        count_crash: bool = True,
        backoff_s: float = 0.0,
        outcome: str | None = None,
    ) -> str | None:
        """Give a running job back: requeue it, or fail it with ``worker_lost``.

        ``count_crash=False`` gives the attempt back without using one up: a graceful release
        (shutdown) or a server that died under the job (the worker was not at fault).
        ``worker=None`` matches any lease owner (the reaper). A requeued job is not claimed
        again for ``backoff_s * 2**(crashes - 1)`` seconds. ``outcome`` names the attempt's
        end (default ``crashed`` or ``released``). Returns the new status or None.
        """
        now = time.time()
        detail = strip_paths(detail)
        outcome = outcome or ("crashed" if count_crash else "released")
        with self.db.write() as conn:
            row = conn.execute(
                "SELECT crashes, lease_owner FROM jobs WHERE id = ? AND attempt = ?"
                " AND status = 'running'",
                (job_id, attempt),
            ).fetchone()
            if row is None or (worker is not None and row["lease_owner"] != worker):
                self._end_attempt(conn, job_id, attempt, "stale", detail, now)
                return None
            crashes = row["crashes"] + (1 if count_crash else 0)
            if crashes >= max_attempts:
                status, failure = "failed", "worker_lost"
                message = f"worker_lost: {crashes} attempts crashed; last: {detail}"
            else:
                status, failure = "accepted", None
                message = f"requeued after attempt {attempt}: {detail}"
            delay = backoff_s * 2 ** (crashes - 1) if count_crash and crashes else 0.0
            conn.execute(
                "UPDATE jobs SET status = ?, crashes = ?, failure = ?, message = ?,"
                " lease_owner = NULL, lease_expires = NULL, updated = ?, not_before = ?,"
                " finished = CASE WHEN ? = 'failed' THEN ? ELSE NULL END,"
                " version = version + 1 WHERE id = ?",
                (
                    status,
                    crashes,
                    failure,
                    message,
                    now,
                    now + min(delay, 60.0),
                    status,
                    now,
                    job_id,
                ),
            )
            self._end_attempt(conn, job_id, attempt, outcome, detail, now)
        return status

    def expired(self, *, now: float | None = None) -> list[tuple[str, int]]:
        """``(job_id, attempt)`` of running jobs whose lease has run out."""
        rows = (
            self.db.read()
            .execute(
                "SELECT id, attempt FROM jobs WHERE status = 'running' AND members IS NULL"
                " AND lease_expires < ?",
                (time.time() if now is None else now,),
            )
            .fetchall()
        )
        return [(r["id"], r["attempt"]) for r in rows]

    def attempts(self, job_id: str) -> list[dict[str, Any]]:
        rows = (
            self.db.read()
            .execute("SELECT * FROM attempts WHERE job_id = ? ORDER BY attempt", (job_id,))
            .fetchall()
        )
        return [dict(r) for r in rows]

    def end_attempt(self, *, job_id: str, attempt: int, outcome: str, detail: str) -> None:
        with self.db.write() as conn:
            self._end_attempt(conn, job_id, attempt, outcome, detail, time.time())

    @staticmethod
    def _end_attempt(
        conn: Any, job_id: str, attempt: int, outcome: str, detail: str, now: float
    ) -> None:
        conn.execute(
            "UPDATE attempts SET ended = ?, outcome = ?, detail = ? WHERE job_id = ?"
            " AND attempt = ? AND ended IS NULL",
            (now, outcome, strip_paths(detail)[:2000], job_id, attempt),
        )
