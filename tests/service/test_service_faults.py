"""The service under real faults, each charged to its cause: a job that fills the disk (on a
small tmpfs the test mounts, with the job table on it too), a worker with no room even for
its outcome, three SIGKILLs of the server under a healthy job, and a job that runs out of
its memory limit."""

from __future__ import annotations

import errno
import json
import os
import shutil
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import httpx
import pytest

from cem_core import example_case
from cem_service.db import Database
from cem_service.executors import read_outcome
from cem_service.store import JobStore
from cem_service.worker import EXIT_DISK_FULL
from svc_harness import Server, attempts, chain_case, pid_alive, submit, wait_for, wait_status

PROBLEM = "application/problem+json"
DISK_BYTES = 16 * 1024**2
# Peak address space measured with one thread: ~350 MB for the small examples, ~720 MB for
# 150 000 deposited discs. Kernels must come from the Numba cache: compiling needs more.
MEMORY_LIMIT = 480_000_000


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Path]:
    """A tmpfs of DISK_BYTES mounted for this test (needs root: CAP_SYS_ADMIN)."""
    where = tmp_path / "disk"
    where.mkdir()
    if os.geteuid() != 0:
        pytest.skip("mounting a small filesystem needs root (CAP_SYS_ADMIN)")
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={DISK_BYTES}", "tmpfs", str(where)],
        capture_output=True,
        text=True,
        timeout=30,
    )
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip()}")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], capture_output=True, timeout=30)


def ready(server: Server) -> bool:
    try:
        return httpx.get(server.url + "/ready", timeout=5).status_code == 200
    except httpx.HTTPError:
        return False


def test_a_job_that_fills_the_disk_fails_as_disk_full_and_the_server_stays_ready(
    small_disk: Path, server_factory: Callable[..., Server]
) -> None:
    data = small_disk / "data"  # the job table too: its writes fail while the disk is full
    server = server_factory(env={"CEM_WORKERS": "1"}, data_dir=data)
    flood = chain_case(400, 0.06, every=1)  # 2400 frames of 400 discs: about 37 MB
    with server.client() as c:
        job_id = submit(c, flood).json()["jobID"]
        info = wait_status(c, job_id, ("successful", "failed"), timeout=180)
        assert (info["status"], info["failure"], info["attempt"]) == ("failed", "disk_full", 1), (
            info,
            server.tail(),
        )
        assert info["message"].startswith("disk_full") and str(small_disk) not in info["message"]
        assert [a["outcome"] for a in attempts(server, job_id)] == ["failed"]  # not retried
        # its files are gone and the space is back
        assert not any((data / "work").iterdir())
        assert not (data / "results" / job_id).exists() or not any(
            (data / "results" / job_id).iterdir()
        )
        assert shutil.disk_usage(small_disk).free > DISK_BYTES // 2
        wait_for(lambda: ready(server), 10, what="/ready 200 after the full disk")
        results = c.get(f"/jobs/{job_id}/results")
        assert results.status_code == 507, results.text
        assert results.headers["content-type"].startswith(PROBLEM)
        assert results.json()["failure"] == "disk_full"
        # the table takes writes again: a new job is accepted and runs
        small = submit(c, example_case("rebound"))
        assert small.status_code == 201, small.text
        done = wait_status(c, small.json()["jobID"], ("successful", "failed"), timeout=120)
        assert done["status"] == "successful", done
    assert ready(server)


def fill(path: Path) -> None:
    """Write ``path`` until the filesystem refuses."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT)
    try:
        while True:
            os.write(fd, b"\0" * 65536)
    except OSError as exc:
        assert exc.errno == errno.ENOSPC, exc
    finally:
        os.close(fd)


def test_a_worker_that_cannot_write_at_all_says_disk_full_by_its_exit_code(
    small_disk: Path,
) -> None:
    fill(small_disk / "filler")
    work = small_disk / "work" / "job.1"
    spec = {
        "job_id": "job",
        "attempt": 1,
        "case": example_case("rebound"),
        "work_dir": str(work),
        "result_dir": str(small_disk / "results" / "job" / "1"),
        "limits": {},
    }
    done = subprocess.run(
        [sys.executable, "-m", "cem_service.worker"],
        input=json.dumps(spec).encode(),
        capture_output=True,
        timeout=120,
    )
    assert done.returncode == EXIT_DISK_FULL, done.stderr.decode()[-2000:]
    outcome = read_outcome(work, done.returncode)
    assert (outcome["status"], outcome["failure"]) == ("failed", "disk_full")


def running_with_progress(server: Server, job_id: str, attempt: int) -> int:
    """Wait until ``attempt`` of the job runs and has made progress; its worker's pid."""
    pid_file = server.data_dir / "work" / f"{job_id}.{attempt}" / "pid"
    pid = int(wait_for(lambda: pid_file.exists() and pid_file.read_text(), 60, what="pid"))
    with server.client() as c:
        wait_for(lambda: c.get(f"/jobs/{job_id}").json()["progress"] > 0, 60, what="progress")
    return pid


def test_server_sigkills_do_not_use_a_healthy_jobs_attempts(
    server_factory: Callable[..., Server],
) -> None:
    # max_attempts = 2: three restarts counted as crashes would fail the job as worker_lost
    server = server_factory(env={"CEM_WORKERS": "1", "CEM_MAX_ATTEMPTS": "2"})
    with server.client() as c:
        job_id = submit(c, chain_case(1000, 0.5)).json()["jobID"]  # several seconds
    for attempt in (1, 2, 3):
        if attempt > 1:
            server.start()  # same data directory, a new process
        pid = running_with_progress(server, job_id, attempt)
        server.kill()
        wait_for(lambda p=pid: not pid_alive(p), 10, what="the worker to die with its server")
    server.start()
    with server.client() as c:
        info = wait_status(c, job_id, ("successful", "failed"), timeout=180)
    assert (info["status"], info["attempt"]) == ("successful", 4), info
    job = JobStore(Database(server.data_dir / "jobs.sqlite3")).get(job_id)
    assert job is not None and job.crashes == 0
    outcomes = [a["outcome"] for a in attempts(server, job_id)]
    assert outcomes == ["interrupted"] * 3 + ["successful"]


def test_out_of_memory_fails_at_once_as_memory_limit(
    server_factory: Callable[..., Server], tmp_path: Path
) -> None:
    limited = server_factory(
        data_dir=tmp_path / "oom",
        env={
            "CEM_WORKERS": "2",
            "CEM_MAX_ATTEMPTS": "3",
            "CEM_LIMIT_MEMORY_BYTES": str(MEMORY_LIMIT),
        },
    )
    with limited.client() as c:
        hungry = chain_case(1, 5e-5)  # 150 000 deposited discs: ~720 MB of address space
        hungry["elements"] = {
            "generator": "deposition",
            "box": [0, 0, 200, 200],
            "count": 150_000,
            "sizes": [{"diameter": 0.16, "fraction": 1}],
        }
        bad = submit(c, hungry).json()["jobID"]
        good = submit(c, example_case("rebound")).json()["jobID"]
        info = wait_status(c, bad, ("failed", "successful"), timeout=120)
        assert (info["status"], info["failure"], info["attempt"]) == (
            "failed",
            "memory_limit",
            1,
        ), info
        assert info["message"].startswith("memory_limit") and str(MEMORY_LIMIT) in info["message"]
        assert "/" not in info["message"]  # no server path
        assert [a["outcome"] for a in attempts(limited, bad)] == ["failed"]  # not retried
        results = c.get(f"/jobs/{bad}/results")
        assert results.status_code == 422, results.text
        assert results.headers["content-type"].startswith(PROBLEM)
        assert results.json()["failure"] == "memory_limit"
        assert wait_status(c, good, ("successful", "failed"))["status"] == "successful"
