"""Failures charged to the right cause, decided without subprocesses: a write that fails on a
full disk, a COMMIT that fails, a server that died under a job, the worker's reading of an
error (out of memory, no space, file too large) and failure texts without server paths.

The same with real servers, workers and a real small filesystem: test_service_faults.py."""

from __future__ import annotations

import dataclasses
import errno
import socket
import sqlite3
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

from cem_service.db import Database
from cem_service.executors import read_outcome
from cem_service.records import strip_paths
from cem_service.store import JobStore
from cem_service.worker import EXIT_DISK_FULL, resource_cause
from test_service_supervisor import FakeHandle, make, run_ticks, submit


def dead_server() -> str:
    """A lease owner naming a process of this host that does not exist (pids stay < 2**22)."""
    return f"{socket.gethostname()}:{2**22 + 1}:deadbeef"


def test_a_failed_commit_leaves_the_connection_usable(tmp_path: Path) -> None:
    db = Database(tmp_path / "jobs.sqlite3")
    conn = db.connection()
    conn.execute("PRAGMA foreign_keys = ON")
    conn.execute("CREATE TABLE parent (id INTEGER PRIMARY KEY)")
    conn.execute(
        "CREATE TABLE child (p INTEGER REFERENCES parent(id) DEFERRABLE INITIALLY DEFERRED)"
    )
    # a deferred constraint fails at COMMIT and leaves the transaction open, as SQLite may
    # after a failed write on a full disk
    with pytest.raises(sqlite3.IntegrityError), db.write() as c:
        c.execute("INSERT INTO child VALUES (42)")
    assert not db.connection().in_transaction
    with db.write() as c:  # the next transaction begins (it failed here before)
        c.execute("INSERT INTO parent VALUES (1)")
    assert db.read().execute("SELECT COUNT(*) FROM parent").fetchone()[0] == 1
    assert db.read().execute("SELECT COUNT(*) FROM child").fetchone()[0] == 0


@dataclasses.dataclass
class DiskFull(FakeHandle):
    """A worker that filled the disk: its files stay until the supervisor deletes them."""

    def __post_init__(self) -> None:
        (self.work_dir / "out").mkdir(parents=True, exist_ok=True)
        (self.work_dir / "out" / "trajectory.h5").write_bytes(b"x" * 1000)

    def poll(self) -> dict[str, Any] | None:
        self.polls += 1  # still running for two ticks, then ended by the full disk
        if self.polls < 3:
            return None
        return {"status": "failed", "failure": "disk_full", "message": "disk_full: ..."}


@contextmanager
def full_while_files_exist(store: JobStore, work_dir: Path) -> Iterator[list[str]]:
    """Every write fails while an attempt's ``out`` directory exists, as on a full disk."""
    real = store.db.write
    refused: list[str] = []

    @contextmanager
    def write() -> Iterator[sqlite3.Connection]:
        if any(work_dir.glob("*/out")):
            refused.append("write")
            raise sqlite3.OperationalError("database or disk is full")
        with real() as conn:
            yield conn

    store.db.write = write  # type: ignore[method-assign]
    try:
        yield refused
    finally:
        store.db.write = real  # type: ignore[method-assign]


def test_a_job_that_filled_the_disk_is_freed_before_any_write(tmp_path: Path) -> None:
    sup, store, _ = make(tmp_path, [])
    job_id = submit(store)
    sup.tick()  # claimed
    handle = DiskFull(job_id, 1, sup.settings.work_dir / f"{job_id}.1", "disk_full")
    sup.running[(job_id, 1)].handle = handle
    sup.running[(job_id, 1)].last_beat = 0.0  # the lease is due for renewal on every tick
    with full_while_files_exist(store, sup.settings.work_dir) as refused:
        run_ticks(sup, 5)  # raises if a step fails
    assert refused, "the heartbeat met the full disk"
    job = store.get(job_id)
    assert job is not None and (job.status, job.failure, job.attempt) == (
        "failed",
        "disk_full",
        1,
    )
    assert not sup.running and not any(sup.settings.work_dir.iterdir())
    assert sup.last_error is None


def test_an_outcome_whose_write_failed_is_settled_on_the_next_tick(tmp_path: Path) -> None:
    sup, store, _ = make(tmp_path, ["fail"])
    job_id = submit(store)
    sup.tick()
    real, calls = store.finish, []

    def finish(**kw: Any) -> bool:
        calls.append(kw["status"])
        if len(calls) == 1:
            raise sqlite3.OperationalError("database or disk is full")
        return real(**kw)

    store.finish = finish  # type: ignore[method-assign]
    sup.tick()
    assert store.get(job_id).status == "running"  # type: ignore[union-attr]
    assert sup.last_error and "disk is full" in sup.last_error
    sup.tick()
    job = store.get(job_id)
    assert job is not None and (job.status, job.failure) == ("failed", "unstable_time_step")
    assert calls == ["failed", "failed"] and sup.last_error is None


def test_server_deaths_do_not_use_the_jobs_attempts(tmp_path: Path) -> None:
    sup, store, _ = make(tmp_path, ["ok"])
    job_id = submit(store)
    for n in range(1, 5):  # more server deaths than max_attempts = 3
        claim = store.claim(worker=dead_server(), lease_s=3600)
        assert claim is not None and claim.attempt == n
        sup._reap()
        assert store.get(job_id).status == "accepted"  # type: ignore[union-attr]
    run_ticks(sup, 5)
    job = store.get(job_id)
    assert job is not None and (job.status, job.attempt, job.crashes) == ("successful", 5, 0)
    outcomes = [a["outcome"] for a in store.attempts(job_id)]
    assert outcomes == ["interrupted"] * 4 + ["successful"]


def h5py_like(text: str) -> OSError:
    return OSError(f"Can't write data ({text})")  # h5py gives no errno, only the text


@pytest.mark.parametrize(
    "exc, cause",
    [
        (MemoryError(), "memory_limit"),
        (MemoryError("Unable to allocate 1.2 GiB for an array"), "memory_limit"),
        (OSError(errno.ENOSPC, "No space left on device"), "disk_full"),
        (h5py_like("errno = 28, error message = 'No space left on device'"), "disk_full"),
        (OSError(errno.EFBIG, "File too large"), "output_size_limit"),
        (h5py_like("error message = 'File too large'"), "output_size_limit"),
        (OSError(errno.EACCES, "Permission denied"), None),
        (ValueError("bad"), None),
    ],
)
def test_the_worker_names_resource_causes(exc: BaseException, cause: str | None) -> None:
    assert resource_cause(exc) == cause
    wrapped = RuntimeError("while writing frame 12")
    wrapped.__cause__ = exc
    assert resource_cause(wrapped) == cause


def test_an_outcome_the_full_disk_kept_from_being_written(tmp_path: Path) -> None:
    outcome = read_outcome(tmp_path, EXIT_DISK_FULL)
    assert (outcome["status"], outcome["failure"]) == ("failed", "disk_full")
    assert read_outcome(tmp_path, 3)["status"] == "crashed"


def test_failure_texts_name_no_server_path(tmp_path: Path) -> None:
    where = tmp_path.resolve() / "work" / "job.1" / "progress.tmp"
    text = f"OSError: [Errno 28] No space left on device: '{where}'"
    assert strip_paths(text) == "OSError: [Errno 28] No space left on device: 'progress.tmp'"
    kept = "cannot read /particles/all/position at 3 m/s; dt / 2; see http://host/a/b"
    assert strip_paths(kept) == kept
    store = JobStore(Database(tmp_path / "jobs.sqlite3"))
    job, _ = store.submit(
        owner="a", process_id="p", case={}, request_hash="h", idem_key=None, max_active=9
    )
    store.claim(worker="w", lease_s=60)
    store.finish(job_id=job.id, attempt=1, worker="w", status="failed", message=text)
    stored = store.get(job.id)
    assert stored is not None and str(tmp_path.resolve()) not in stored.message
    assert str(tmp_path.resolve()) not in store.attempts(job.id)[0]["detail"]
