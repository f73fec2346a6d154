"""The supervisor's decisions with a scripted in-process executor (no subprocesses).

The end-to-end tests (test_e2e_*.py) do the same with real workers and real signals; these
check each decision quickly and deterministically.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any

import pytest

from cem_service.db import Database
from cem_service.settings import Limits, Settings
from cem_service.store import JobStore
from cem_service.supervisor import Supervisor


@dataclasses.dataclass
class FakeHandle:
    job_id: str
    attempt: int
    work_dir: Path
    behaviour: str  # ok | crash | fail | hang | stubborn | xcpu
    started: float = dataclasses.field(default_factory=time.monotonic)
    signals: list[str] = dataclasses.field(default_factory=list)
    polls: int = 0

    def poll(self) -> dict[str, Any] | None:
        self.polls += 1
        if self.behaviour == "ok" and self.polls > 1:
            rd = self.work_dir.parent.parent / "results" / self.job_id / str(self.attempt)
            rd.mkdir(parents=True, exist_ok=True)
            return {
                "status": "successful",
                "message": "complete",
                "manifest": {"x": 1},
                "result_dir": str(rd),
            }
        if self.behaviour == "crash":
            return {
                "status": "crashed",
                "failure": "signal",
                "signal": "SIGKILL",
                "message": "worker killed by SIGKILL",
            }
        if self.behaviour == "xcpu":
            return {
                "status": "crashed",
                "failure": "signal",
                "signal": "SIGXCPU",
                "message": "worker killed by SIGXCPU",
            }
        if self.behaviour == "fail":
            return {"status": "failed", "failure": "unstable_time_step", "message": "dt"}
        if "cancel" in self.signals and self.behaviour == "hang":
            return {"status": "cancelled", "message": "cancelled"}
        if "kill" in self.signals:
            return {"status": "crashed", "signal": "SIGKILL", "message": "killed"}
        return None

    def request_stop(self) -> None:
        self.signals.append("cancel")

    def terminate(self) -> None:
        self.signals.append("term")

    def kill(self) -> None:
        self.signals.append("kill")


class FakeExecutor:
    def __init__(self, script: list[str], slots: int = 1) -> None:
        self.script = list(script)
        self.slots = slots
        self.handles: list[FakeHandle] = []

    def capacity(self) -> int:
        live = [h for h in self.handles if not getattr(h, "ended", False)]
        return max(0, self.slots - len(live))

    def start(self, spec: dict[str, Any]) -> FakeHandle:
        behaviour = self.script.pop(0) if self.script else "ok"
        if behaviour == "unstartable":
            raise OSError("fork failed")
        h = FakeHandle(spec["job_id"], spec["attempt"], Path(spec["work_dir"]), behaviour)
        original = h.poll

        def poll() -> dict[str, Any] | None:
            out = original()
            if out is not None:
                h.ended = True  # type: ignore[attr-defined]
            return out

        h.poll = poll  # type: ignore[method-assign]
        self.handles.append(h)
        return h

    def maintain(self) -> None:
        pass

    def shutdown(self) -> None:
        pass


def make(tmp_path: Path, script: list[str], **kw: Any) -> tuple[Supervisor, JobStore, FakeExecutor]:
    settings = Settings(
        data_dir=tmp_path,
        stop_grace_s=kw.pop("grace", 0.05),
        lease_s=5,
        retry_backoff_s=0.0,
        max_attempts=3,
        **kw,
    )
    store = JobStore(Database(settings.db_path))
    ex = FakeExecutor(script)
    sup = Supervisor(settings, store, ex)
    settings.work_dir.mkdir(parents=True, exist_ok=True)
    return sup, store, ex


def submit(store: JobStore) -> str:
    job, _ = store.submit(
        owner="a",
        process_id="cem-simulation",
        case={},
        request_hash="h",
        idem_key=None,
        max_active=10,
    )
    return job.id


def run_ticks(sup: Supervisor, n: int = 30, sleep: float = 0.0) -> None:
    for _ in range(n):
        sup.tick()
        if sleep:
            time.sleep(sleep)


def test_success_commits_manifest(tmp_path: Path) -> None:
    sup, store, _ = make(tmp_path, ["ok"])
    job_id = submit(store)
    run_ticks(sup, 5)
    job = store.get(job_id)
    assert job is not None and job.status == "successful" and job.manifest == {"x": 1}


def test_crash_then_success_on_attempt_2(tmp_path: Path) -> None:
    sup, store, _ = make(tmp_path, ["crash", "ok"])
    job_id = submit(store)
    run_ticks(sup, 8)
    job = store.get(job_id)
    assert job is not None and (job.status, job.attempt, job.crashes) == ("successful", 2, 1)
    assert [a["outcome"] for a in store.attempts(job_id)] == ["crashed", "successful"]


def test_poison_fails_after_max_attempts_and_others_finish(tmp_path: Path) -> None:
    sup, store, _ = make(tmp_path, ["crash", "crash", "crash", "ok"])
    poison = submit(store)
    time.sleep(0.01)
    good = submit(store)
    run_ticks(sup, 20)
    p, g = store.get(poison), store.get(good)
    assert p is not None and (p.status, p.failure, p.attempt) == ("failed", "worker_lost", 3)
    assert g is not None and g.status == "successful"


def test_numerical_failure_is_not_retried(tmp_path: Path) -> None:
    sup, store, _ = make(tmp_path, ["fail"])
    job_id = submit(store)
    run_ticks(sup, 5)
    job = store.get(job_id)
    assert job is not None and (job.status, job.failure, job.attempt) == (
        "failed",
        "unstable_time_step",
        1,
    )


def test_cpu_limit_fails_at_once(tmp_path: Path) -> None:
    sup, store, _ = make(tmp_path, ["xcpu"])
    job_id = submit(store)
    run_ticks(sup, 5)
    job = store.get(job_id)
    assert job is not None and (job.status, job.failure) == ("failed", "cpu_time_limit")


@pytest.mark.parametrize(
    "behaviour, expected", [("hang", ["cancel"]), ("stubborn", ["cancel", "term", "kill"])]
)
def test_dismiss_running_stops_worker(tmp_path: Path, behaviour: str, expected: list[str]) -> None:
    sup, store, ex = make(tmp_path, [behaviour])
    job_id = submit(store)
    run_ticks(sup, 2)
    assert store.get(job_id).status == "running"  # type: ignore[union-attr]
    store.dismiss(job_id, owner="a")
    run_ticks(sup, 40, sleep=0.01)
    assert ex.handles[0].signals == expected
    assert not sup.running
    assert store.get(job_id).status == "dismissed"  # type: ignore[union-attr]
    assert store.attempts(job_id)[0]["outcome"] == "cancelled"


def test_wall_clock_limit(tmp_path: Path) -> None:
    sup, store, _ = make(tmp_path, ["hang"], limits=Limits(wall_s=0.05))
    job_id = submit(store)
    run_ticks(sup, 30, sleep=0.01)
    job = store.get(job_id)
    assert job is not None and (job.status, job.failure) == ("failed", "wall_clock_limit")


def test_dead_lease_owner_on_this_host_is_reaped(tmp_path: Path) -> None:
    sup, store, _ = make(tmp_path, ["ok"])
    job_id = submit(store)
    import socket

    # a lease held by a process of this host that no longer exists (pid 2**22 + 1 is unused)
    dead = f"{socket.gethostname()}:{2**22 + 1}:deadbeef"
    assert store.claim(worker=dead, lease_s=3600) is not None
    run_ticks(sup, 6)
    job = store.get(job_id)
    # the server died, not the worker: no attempt is used up
    assert job is not None and (job.status, job.attempt, job.crashes) == ("successful", 2, 0)


def test_shutdown_releases_without_using_an_attempt(tmp_path: Path) -> None:
    sup, store, _ = make(tmp_path, ["hang"])
    job_id = submit(store)
    run_ticks(sup, 2)
    sup._stop.set()
    sup._shutdown()
    job = store.get(job_id)
    assert job is not None and (job.status, job.crashes) == ("accepted", 0)


def test_a_worker_that_cannot_start_gives_the_job_back(tmp_path: Path) -> None:
    sup, store, _ = make(tmp_path, ["unstartable", "ok"])
    job_id = submit(store)
    run_ticks(sup, 6)
    job = store.get(job_id)
    assert job is not None and (job.status, job.attempt, job.crashes) == ("successful", 2, 1)
