"""Fair share: the queue interleaves owners, so one owner's backlog cannot starve another's
job; first in the job table, then on a real server with one worker."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from cem_core import example_case
from cem_service.db import Database
from cem_service.store import JobStore
from cem_service.tokens import TokenStore
from svc_harness import Server, submit, wait_status


def enqueue(store: JobStore, owner: str, n: int) -> list[str]:
    return [
        store.submit(
            owner=owner,
            process_id="cem-simulation",
            case={"n": i},
            request_hash=f"{owner}{i}",
            idem_key=None,
            max_active=100,
        )[0].id
        for i in range(n)
    ]


def owner_of(store: JobStore, job_id: str) -> str:
    job = store.get(job_id)
    assert job is not None
    return job.owner


def test_one_slot_alternates_owners(tmp_path: Path) -> None:
    store = JobStore(Database(tmp_path / "jobs.sqlite3"))
    enqueue(store, "a", 4)
    enqueue(store, "b", 2)  # after all of a's
    order = []
    while (claim := store.claim(worker="w", lease_s=60)) is not None:
        order.append(owner_of(store, claim.job_id))
        store.finish(job_id=claim.job_id, attempt=1, worker="w", status="successful", message="ok")
    assert order == ["a", "b", "a", "b", "a", "a"]


def test_an_owner_with_fewer_running_jobs_goes_first(tmp_path: Path) -> None:
    store = JobStore(Database(tmp_path / "jobs.sqlite3"))
    enqueue(store, "a", 5)
    enqueue(store, "b", 1)
    enqueue(store, "c", 1)
    # three slots: one job of each owner runs, the oldest of each first
    running = [store.claim(worker="w", lease_s=60) for _ in range(3)]
    assert [owner_of(store, c.job_id) for c in running if c] == ["a", "b", "c"]
    # c's job ends: a is the only owner left with work, so a gets the slot
    assert running[2] is not None
    store.finish(job_id=running[2].job_id, attempt=1, worker="w", status="successful", message="ok")
    nxt = store.claim(worker="w", lease_s=60)
    assert nxt is not None and owner_of(store, nxt.job_id) == "a"


def test_a_backlog_does_not_starve_another_owner_on_a_server(
    server_factory: Callable[..., Server], tmp_path: Path
) -> None:
    data = tmp_path / "data"
    tokens = TokenStore(Database(data / "jobs.sqlite3"))
    alice, bob = tokens.create(owner="alice"), tokens.create(owner="bob")
    case = example_case("rebound")
    case["duration"] = 0.05  # a short job
    # queue everything with no slot, so the order of the claims is the queue's alone
    queued = server_factory(env={"CEM_WORKERS": "0"}, data_dir=data)
    with queued.client(alice) as a, queued.client(bob) as b:
        backlog = [submit(a, case).json()["jobID"] for _ in range(4)]
        late = submit(b, case).json()["jobID"]
    queued.stop()
    server = server_factory(env={"CEM_WORKERS": "1"}, data_dir=data)
    with server.client(alice) as a, server.client(bob) as b:
        infos = [wait_status(a, j, ("successful", "failed"), timeout=120) for j in backlog]
        infos.append(wait_status(b, late, ("successful", "failed"), timeout=120))
    assert [i["status"] for i in infos] == ["successful"] * 5, infos
    store = JobStore(Database(data / "jobs.sqlite3"))
    started = sorted((store.get(j).started, j) for j in [*backlog, late])  # type: ignore[union-attr]
    # FIFO would run bob's job last; fair share runs it right after alice's first
    assert [j for _, j in started] == [backlog[0], late, *backlog[1:]]
