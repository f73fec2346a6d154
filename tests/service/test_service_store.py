"""The job table on its own: transitions, fencing, idempotency, quotas, tokens."""

from __future__ import annotations

import sqlite3
import threading
import time
from pathlib import Path

import pytest

from cem_service.db import Database
from cem_service.store import IdempotencyConflict, JobStore, TooManyActiveJobs
from cem_service.tokens import TokenStore

CASE = {"schema_version": 1, "dt": 1e-6}


@pytest.fixture
def store(tmp_path: Path) -> JobStore:
    return JobStore(Database(tmp_path / "jobs.sqlite3"))


def submit(
    store: JobStore,
    owner: str = "alice",
    key: str | None = None,
    h: str = "h1",
    max_active: int = 100,
):
    return store.submit(
        owner=owner,
        process_id="cem-simulation",
        case=CASE,
        request_hash=h,
        idem_key=key,
        max_active=max_active,
    )


def test_pragmas_wal_and_full_sync(store: JobStore) -> None:
    conn = store.db.read()
    assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert conn.execute("PRAGMA synchronous").fetchone()[0] == 2  # FULL


def test_submit_claim_finish_is_fenced(store: JobStore) -> None:
    job, created = submit(store)
    assert created and job.status == "accepted" and job.attempt == 0
    claim = store.claim(worker="w1", lease_s=10)
    assert claim is not None and claim.job_id == job.id and claim.attempt == 1
    assert store.claim(worker="w2", lease_s=10) is None  # nothing else queued
    assert store.heartbeat(job_id=job.id, attempt=1, worker="w1", lease_s=10, progress=40)
    assert not store.heartbeat(job_id=job.id, attempt=1, worker="w2", lease_s=10, progress=50)
    # lost lease: requeued, next claim is attempt 2; attempt 1 can no longer write
    assert (
        store.lost(job_id=job.id, attempt=1, worker=None, detail="x", max_attempts=3) == "accepted"
    )
    claim2 = store.claim(worker="w2", lease_s=10)
    assert claim2 is not None and claim2.attempt == 2
    assert not store.finish(
        job_id=job.id,
        attempt=1,
        worker="w1",
        status="successful",
        message="stale",
        manifest={"a": 1},
        result_dir="/x",
    )
    assert store.finish(
        job_id=job.id,
        attempt=2,
        worker="w2",
        status="successful",
        message="ok",
        manifest={"a": 2},
        result_dir="/y",
    )
    final = store.get(job.id)
    assert final is not None
    assert (final.status, final.progress, final.manifest, final.crashes) == (
        "successful",
        100,
        {"a": 2},
        1,
    )
    outcomes = [a["outcome"] for a in store.attempts(job.id)]
    assert outcomes == ["crashed", "successful"]


def test_worker_lost_after_max_attempts(store: JobStore) -> None:
    job, _ = submit(store)
    for n in range(1, 4):
        claim = store.claim(worker="w", lease_s=10)
        assert claim is not None and claim.attempt == n
        status = store.lost(job_id=job.id, attempt=n, worker="w", detail="boom", max_attempts=3)
    assert status == "failed"
    final = store.get(job.id)
    assert final is not None and final.failure == "worker_lost" and final.crashes == 3
    assert store.claim(worker="w", lease_s=10) is None


def test_graceful_release_does_not_use_an_attempt(store: JobStore) -> None:
    job, _ = submit(store)
    for _ in range(5):
        claim = store.claim(worker="w", lease_s=10)
        assert claim is not None
        assert (
            store.lost(
                job_id=job.id,
                attempt=claim.attempt,
                worker="w",
                detail="shutdown",
                max_attempts=3,
                count_crash=False,
            )
            == "accepted"
        )
    final = store.get(job.id)
    assert final is not None and final.status == "accepted" and final.crashes == 0


def test_expired_leases(store: JobStore) -> None:
    job, _ = submit(store)
    store.claim(worker="w", lease_s=0.01)
    time.sleep(0.05)
    assert store.expired() == [(job.id, 1)]


def test_dismiss_queued_and_owner_isolation(store: JobStore) -> None:
    job, _ = submit(store)
    assert store.get(job.id, owner="bob") is None
    assert store.dismiss(job.id, owner="bob") is None
    found = store.dismiss(job.id, owner="alice")
    assert found is not None and found[0].status == "dismissed" and found[1] == "accepted"
    assert store.claim(worker="w", lease_s=10) is None


def test_idempotency(store: JobStore) -> None:
    a, created_a = submit(store, key="k1", h="same")
    b, created_b = submit(store, key="k1", h="same")
    assert created_a and not created_b and a.id == b.id
    with pytest.raises(IdempotencyConflict):
        submit(store, key="k1", h="other")
    c, created_c = submit(store, owner="bob", key="k1", h="other")  # keys are per owner
    assert created_c and c.id != a.id


def test_active_job_quota(store: JobStore) -> None:
    submit(store, max_active=2)
    submit(store, max_active=2)
    with pytest.raises(TooManyActiveJobs):
        submit(store, max_active=2)
    submit(store, owner="bob", max_active=2)


def test_list_pages(store: JobStore) -> None:
    ids = [submit(store)[0].id for _ in range(5)]
    page1 = store.list_jobs(owner="alice", limit=3)
    page2 = store.list_jobs(owner="alice", limit=3, after=(page1[-1].created, page1[-1].id))
    got = [j.id for j in page1 + page2]
    assert sorted(got) == sorted(ids) and len(set(got)) == 5
    assert store.list_jobs(owner="bob") == []


def test_concurrent_claims_never_share_a_job(tmp_path: Path) -> None:
    db_path = tmp_path / "jobs.sqlite3"
    store = JobStore(Database(db_path))
    for _ in range(20):
        submit(store)
    claimed: list[str] = []
    lock = threading.Lock()

    def claimer(name: str) -> None:
        own = JobStore(Database(db_path))
        while (c := own.claim(worker=name, lease_s=10)) is not None:
            with lock:
                claimed.append(c.job_id)

    threads = [threading.Thread(target=claimer, args=(f"w{i}",)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30)
    assert len(claimed) == 20 and len(set(claimed)) == 20


def test_tokens_hashed(tmp_path: Path) -> None:
    db = Database(tmp_path / "jobs.sqlite3")
    tokens = TokenStore(db, refresh_s=0)
    assert not tokens.any()
    t = tokens.create(owner="alice")
    assert tokens.any() and tokens.owner_of(t) == "alice"
    assert tokens.owner_of(t + "x") is None
    raw = sqlite3.connect(db.path).execute("SELECT hash FROM tokens").fetchall()
    assert t not in str(raw)
    with pytest.raises(ValueError):
        tokens.create(owner="anonymous")


def test_crashed_job_waits_for_its_backoff(store: JobStore) -> None:
    job, _ = submit(store)
    store.claim(worker="w", lease_s=10)
    store.lost(job_id=job.id, attempt=1, worker="w", detail="x", max_attempts=3, backoff_s=0.3)
    assert store.claim(worker="w", lease_s=10) is None
    time.sleep(0.35)
    claim = store.claim(worker="w", lease_s=10)
    assert claim is not None and claim.attempt == 2


def test_dismissing_a_finished_job_removes_it(store: JobStore) -> None:
    job, _ = submit(store, key="k")
    claim = store.claim(worker="w", lease_s=10)
    assert claim is not None
    store.finish(
        job_id=job.id,
        attempt=1,
        worker="w",
        status="successful",
        message="ok",
        manifest={"a": 1},
        result_dir="/r",
    )
    found = store.dismiss(job.id, owner="alice")
    assert found is not None and found[1] == "successful" and found[0].status == "dismissed"
    assert store.get(job.id) is None and store.list_jobs(owner="alice") == []
    assert store.dismiss(job.id, owner="alice") is None
    again, created = submit(store, key="k")  # the key is free again
    assert created and again.id != job.id


# -- studies: a parent job committed with its members ----------------------------------------
def study(store: JobStore, n: int, owner: str = "alice", max_active: int = 100):
    members = [(k, {**CASE, "name": f"m{k}"}, {"element_steps": 10}) for k in range(n)]
    return store.submit_study(
        owner=owner,
        process_id="cem-sweep",
        inputs={"case": CASE, "grids": {}},
        members=members,
        request_hash=f"study-{n}",
        idem_key=None,
        max_active=max_active,
        cost={"element_steps": 10 * n},
    )


def test_a_study_counts_once_and_its_members_run_in_order(store: JobStore) -> None:
    parent, created = study(store, 5, max_active=2)
    assert created and parent.members == 5 and parent.status == "accepted"
    members = store.members_of(parent.id)
    assert [m.member for m in members] == list(range(5))
    assert {m.parent for m in members} == {parent.id}
    study(store, 3, max_active=2)  # 8 member jobs queued, yet two active jobs
    with pytest.raises(TooManyActiveJobs):
        submit(store, max_active=2)
    # only members are claimed, in the study's order; the parent never is
    claimed = [store.claim(worker="w", lease_s=30) for _ in range(5)]
    assert [c.case["name"] for c in claimed if c] == ["m0", "m1", "m2", "m3", "m4"]
    assert store.get(parent.id).status == "accepted"
    # the list shows the studies, not their members
    listed = store.list_jobs(owner="alice", limit=100)
    assert sorted(j.members for j in listed) == [3, 5]
    tally = {s["id"]: s for s in store.studies()}[parent.id]
    assert (tally["members"], tally["ended"], tally["started"]) == (5, 0, 5)


def test_dismissing_a_study_dismisses_then_removes_its_members(store: JobStore) -> None:
    parent, _ = study(store, 3)
    running = store.claim(worker="w", lease_s=30)
    assert running is not None
    store.finish(
        job_id=running.job_id, attempt=1, worker="w", status="failed", message="x", failure="x"
    )
    store.dismiss(parent.id, owner="alice")
    assert [m.status for m in store.members_of(parent.id)] == ["failed", "dismissed", "dismissed"]
    assert store.get(parent.id).status == "dismissed"
    store.dismiss(parent.id, owner="alice")  # again: the study and all its members removed
    assert store.get(parent.id) is None
    assert all(store.get(m.id) is None for m in store.members_of(parent.id))


def test_a_study_is_finished_under_a_fence(store: JobStore) -> None:
    parent, _ = study(store, 1)
    first = store.begin_study_finish(job_id=parent.id, worker="a")
    second = store.begin_study_finish(job_id=parent.id, worker="b")  # a restarted server
    assert (first, second) == (1, 2)
    stale = dict(job_id=parent.id, status="successful", message="done")
    assert not store.finish(attempt=first, worker="a", **stale)
    assert store.finish(attempt=second, worker="b", **stale)
    assert store.get(parent.id).status == "successful"
    assert store.begin_study_finish(job_id=parent.id, worker="c") is None
