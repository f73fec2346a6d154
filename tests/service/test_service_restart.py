"""SIGKILL the server mid-run, restart it on the same data: every accepted job reaches exactly
one terminal state, with no duplicate and no corrupt file."""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path

import h5py

from cem_core import example_case
from cem_service.db import Database
from cem_service.store import JobStore
from svc_harness import Server, chain_case, pid_alive, submit, wait_for, wait_status


def test_sigkill_server_mid_run_then_restart(
    server_factory: Callable[..., Server], tmp_path: Path
) -> None:
    server = server_factory(env={"CEM_WORKERS": "1"})
    case = example_case("rebound")
    case["duration"] = 0.6  # about 2 s each
    with server.client() as c:
        ids = [submit(c, case).json()["jobID"] for _ in range(3)]
        first = ids[0]
        pid_file = server.data_dir / "work" / f"{first}.1" / "pid"
        pid = int(wait_for(lambda: pid_file.exists() and pid_file.read_text(), 60, what="pid"))
        wait_for(lambda: c.get(f"/jobs/{first}").json()["progress"] > 5, 60, what="progress")
    server.kill()
    wait_for(lambda: not pid_alive(pid), 10, what="orphaned worker to die with its server")

    server.start()  # same data directory, new process
    with server.client() as c:
        infos = [
            wait_status(c, job_id, ("successful", "failed", "dismissed"), timeout=120)
            for job_id in ids
        ]
        assert [i["status"] for i in infos] == ["successful"] * 3, infos
        assert infos[0]["attempt"] == 2  # the interrupted one ran again, once
        listed = c.get("/jobs", params={"limit": 100}).json()["jobs"]
        assert sorted(j["jobID"] for j in listed) == sorted(ids)  # no duplicate job
        store = JobStore(Database(server.data_dir / "jobs.sqlite3"))
        for job_id in ids:
            outcomes = [a["outcome"] for a in store.attempts(job_id)]
            assert outcomes.count("successful") == 1, (job_id, outcomes)
            job = store.get(job_id)
            assert job is not None and job.result_dir is not None
            # only the winning attempt's files remain, and they are whole
            assert sorted(os.listdir(server.data_dir / "results" / job_id)) == [str(job.attempt)]
            manifest = c.get(f"/jobs/{job_id}/results").json()
            body = c.get(manifest["trajectory"]["href"]).content
            assert hashlib.sha256(body).hexdigest() == manifest["trajectory"]["sha256"]
            path = tmp_path / f"{job_id}.h5"
            path.write_bytes(body)
            with h5py.File(path) as f:
                assert f.attrs["status"] == "complete"
    assert not any((server.data_dir / "work").iterdir())  # no stray temporary directory


def test_sigterm_releases_running_job_without_using_an_attempt(
    server_factory: Callable[..., Server],
) -> None:
    server = server_factory(env={"CEM_WORKERS": "1", "CEM_MAX_ATTEMPTS": "1"})
    case = chain_case(1000, 0.5)  # 20,000 steps: several seconds on the current kernels
    with server.client() as c:
        job_id = submit(c, case).json()["jobID"]
        wait_for(lambda: c.get(f"/jobs/{job_id}").json()["progress"] > 5, 60, what="progress")
    server.stop()  # SIGTERM: the worker is stopped between chunks, the job given back
    store = JobStore(Database(server.data_dir / "jobs.sqlite3"))
    job = store.get(job_id)
    assert job is not None and (job.status, job.crashes) == ("accepted", 0)
    server.start()
    with server.client() as c:
        info = wait_status(c, job_id, ("successful", "failed"), timeout=120)
    # max_attempts = 1, so a release counted as a crash would have failed the job
    assert (info["status"], info["attempt"]) == ("successful", 2), info
    assert [a["outcome"] for a in store.attempts(job_id)] == ["released", "successful"]
