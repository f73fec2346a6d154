"""Recovery after a crash: orphaned leases and stale attempt directories.

A server that was SIGKILLed leaves ``running`` jobs whose lease names a process that no
longer exists; its workers died with it (``PR_SET_PDEATHSIG``). :func:`orphans` finds those
jobs at once on this host (and any job on any host whose lease expired); the supervisor
requeues them without counting a crash, since the server died, not the job's worker.
:func:`sweep` removes, at start-up, every temporary or result directory that no live
attempt owns.
"""

from __future__ import annotations

import os
import shutil
import socket
import time
from pathlib import Path

from cem_service.settings import Settings
from cem_service.store import JobStore

__all__ = ["orphans", "sweep"]


def orphans(store: JobStore, me: str) -> list[tuple[str, int, str, str]]:
    """Running jobs whose lease expired, or whose lease owner is a dead process of this host
    (a SIGKILLed server), as ``(job_id, attempt, lease_owner, why)``; ``me`` is our own
    lease. Either way the server under the job is gone, not (as far as anyone can tell) the
    job's fault: a worker that dies while its server lives is settled by that server."""
    rows = (
        store.db.read()
        .execute(
            "SELECT id, attempt, lease_owner, lease_expires FROM jobs WHERE status = 'running'"
            " AND members IS NULL"  # a study has no process: the supervisor finishes it
        )
        .fetchall()
    )
    now, host = time.time(), socket.gethostname()
    out = []
    for r in rows:
        owner = r["lease_owner"] or ""
        expired = r["lease_expires"] is None or r["lease_expires"] < now
        h, _, rest = owner.partition(":")
        pid = rest.partition(":")[0]
        dead = h == host and owner != me and pid.isdigit() and not _pid_alive(int(pid))
        if dead:
            out.append((r["id"], r["attempt"], owner, f"server {owner} died"))
        elif expired:
            out.append((r["id"], r["attempt"], owner, f"lease of server {owner} expired"))
    return out


def sweep(settings: Settings, store: JobStore) -> None:
    """At start-up: remove temporary and result directories no live attempt owns."""
    rows = store.db.read().execute("SELECT id, status, attempt, result_dir FROM jobs").fetchall()
    jobs = {r["id"]: r for r in rows}
    for entry in settings.work_dir.glob("*.*"):
        job_id, _, attempt = entry.name.rpartition(".")
        r = jobs.get(job_id)
        if r is None or r["status"] != "running" or str(r["attempt"]) != attempt:
            shutil.rmtree(entry, ignore_errors=True)
    for job_dir in settings.results_dir.iterdir():
        r = jobs.get(job_dir.name)
        for attempt_dir in job_dir.iterdir():
            keep = r is not None and (
                (
                    r["status"] == "successful"
                    and r["result_dir"]
                    and Path(r["result_dir"]).name == attempt_dir.name
                )
                or (r["status"] == "running" and str(r["attempt"]) == attempt_dir.name)
            )
            if not keep:
                shutil.rmtree(attempt_dir, ignore_errors=True)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
