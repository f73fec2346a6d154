"""The Dask executor against a real external cluster on 127.0.0.1 (issue 28, item 9): a
``dask scheduler`` and ``dask worker`` processes started by the test (:mod:`dask_cluster`),
and ``cem serve --executor dask --scheduler`` pointed at it, by scheduler file or address.

- ``/ready`` counts the cluster's workers, and follows a worker that joins;
- a Dask worker killed under a running attempt is a visible crash: the job reruns as
  attempt 2 (the scheduler's own silent rerun of attempt 1 is refused);
- the attempt of a SIGKILLed server stops on its Dask worker, and the restarted server runs
  the job as attempt 2;
- a sweep's members spread over the workers (each attempt records the Dask worker it ran
  on), and a worker killed mid-sweep costs its member one visible attempt, nothing else
  (issue 30, item 4).
"""

from __future__ import annotations

import json
import os
import signal
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from cem_core import example_case
from dask_cluster import DaskCluster
from svc_harness import Server, attempts, download, pid_alive, submit, wait_for, wait_status

pytest.importorskip("distributed")

JOB_TIMEOUT = 240.0  # [s] a few seconds of compute, on a loaded machine


@pytest.fixture
def cluster(tmp_path: Path) -> Iterator[DaskCluster]:
    c = DaskCluster(tmp_path / "dask")
    try:
        yield c.start(workers=2)
    finally:
        c.stop()


def dask_args(scheduler: str) -> list[str]:
    return ["--executor", "dask", "--scheduler", scheduler]


def ready_workers(server: Server) -> int:
    with server.client() as c:
        return int(c.get("/ready").json()["workers"])


def rebound(duration: float) -> dict:
    case = example_case("rebound")
    case["duration"] = duration  # about 3 s of compute per second of model time
    return case


def test_ready_reports_the_cluster_workers_and_a_job_runs(
    cluster: DaskCluster, server_factory: Callable[..., Server]
) -> None:
    server = server_factory(args=dask_args(str(cluster.scheduler_file)))
    wait_for(lambda: ready_workers(server) == 2, 60, what="/ready: 2 workers")
    cluster.add_worker()
    wait_for(lambda: ready_workers(server) == 3, 120, what="/ready: 3 workers")
    with server.client() as c:
        job_id = submit(c, rebound(0.2)).json()["jobID"]
        info = wait_status(c, job_id, ("successful", "failed"), timeout=JOB_TIMEOUT)
        assert info["status"] == "successful" and info["attempt"] == 1, info
        download(c, job_id)  # sizes and sha256 checked against the manifest


def test_killed_dask_worker_is_a_visible_attempt(
    cluster: DaskCluster, server_factory: Callable[..., Server]
) -> None:
    server = server_factory(args=dask_args(cluster.address))
    wait_for(lambda: ready_workers(server) == 2, 60, what="/ready: 2 workers")
    with server.client() as c:
        job_id = submit(c, rebound(2.0)).json()["jobID"]
        marker = server.data_dir / "work" / f"{job_id}.1" / "dask_task"
        first = json.loads(
            wait_for(
                lambda: marker.exists() and marker.read_text(), 120, what="the Dask task's marker"
            )
        )
        wait_for(lambda: c.get(f"/jobs/{job_id}").json()["progress"] > 5, 120, what="progress")
        os.kill(first["pid"], signal.SIGKILL)  # the Dask worker process; its nanny restarts it
        info = wait_status(c, job_id, ("successful", "failed"), timeout=JOB_TIMEOUT)
        assert info["status"] == "successful" and info["attempt"] == 2, info
        runs = attempts(server, job_id)
        assert [a["outcome"] for a in runs] == ["crashed", "successful"], runs
        assert "Dask worker" in runs[0]["detail"] and str(first["pid"]) in runs[0]["detail"]
        download(c, job_id)
    wait_for(lambda: ready_workers(server) == 2, 120, what="the restarted worker in /ready")


def test_orphaned_attempt_stops_and_the_restarted_server_reruns_it(
    cluster: DaskCluster, server_factory: Callable[..., Server]
) -> None:
    args = dask_args(str(cluster.scheduler_file))
    first = server_factory(args=args)
    wait_for(lambda: ready_workers(first) == 2, 60, what="/ready: 2 workers")
    with first.client() as c:
        job_id = submit(c, rebound(100.0)).json()["jobID"]  # minutes: it cannot end by itself
        wait_for(lambda: c.get(f"/jobs/{job_id}").json()["progress"] > 0, 120, what="progress")
    work = first.data_dir / "work"
    orphan = int((work / f"{job_id}.1" / "pid").read_text())
    first.kill()  # SIGKILL: its Dask client vanishes, the attempt's worker runs on
    wait_for(lambda: not pid_alive(orphan), 60, what="the orphaned attempt's worker to stop")

    second = server_factory(args=args, data_dir=first.data_dir)
    rerun = work / f"{job_id}.2" / "pid"
    with second.client() as c:
        wait_for(rerun.exists, 120, what="attempt 2 to start")
        info = c.get(f"/jobs/{job_id}").json()
        assert info["status"] == "running" and info["attempt"] == 2, info
        pid = int(rerun.read_text())
        assert c.delete(f"/jobs/{job_id}").status_code == 200
        wait_for(lambda: not pid_alive(pid), 60, what="the dismissed attempt to stop")
        assert c.get(f"/jobs/{job_id}").json()["status"] == "dismissed"
    runs = attempts(second, job_id)
    assert [a["attempt"] for a in runs] == [1, 2], runs
    assert runs[0]["ended"] is not None and runs[0]["outcome"] != "successful", runs


def test_a_sweep_spreads_over_the_workers_and_a_killed_worker_costs_one_attempt(
    cluster: DaskCluster, server_factory: Callable[..., Server]
) -> None:
    server = server_factory(args=dask_args(str(cluster.scheduler_file)))
    wait_for(lambda: ready_workers(server) == 2, 60, what="/ready: 2 workers")
    grid = {"elements[0].vy": [-0.5, -1.0, -1.5, -2.0]}  # seconds of compute each
    with server.client() as c:
        r = c.post(
            "/processes/cem-sweep/execution",
            json={"inputs": {"case": rebound(2.0), "grids": grid}},
        )
        assert r.status_code == 201, r.text
        job_id = r.json()["jobID"]
        ids = [m["jobID"] for m in c.get(f"/jobs/{job_id}/members").json()["members"]]
        work = server.data_dir / "work"

        def running_marker() -> tuple[str, dict] | None:
            for member in ids:
                marker = work / f"{member}.1" / "dask_task"
                try:
                    if c.get(f"/jobs/{member}").json()["progress"] > 5:
                        return member, json.loads(marker.read_text())
                except (OSError, ValueError):
                    continue
            return None

        victim, first = wait_for(running_marker, 120, what="a member running on Dask")
        os.kill(first["pid"], signal.SIGKILL)  # that Dask worker; its nanny restarts it
        info = wait_status(c, job_id, ("successful", "failed"), timeout=2 * JOB_TIMEOUT)
        assert info["status"] == "successful", info
        results = c.get(f"/jobs/{job_id}/results").json()
        table = c.get(results["table"]["href"]).json()
        members = {m["jobID"]: m for m in c.get(results["members"]["href"]).json()}
    assert [r["status"] for r in table["members"]] == ["complete"] * 4
    for member in ids:
        runs = [a["outcome"] for a in members[member]["attempts"]]
        assert runs == (["crashed", "successful"] if member == victim else ["successful"]), (
            member,
            members[member]["attempts"],
        )
    lost = members[victim]["attempts"][0]
    assert "Dask worker" in lost["detail"] and lost["ran_on"] == first["worker"]
    # two single-threaded workers ran the first two members at once: both took members
    first_runs = {members[m]["attempts"][0]["ran_on"] for m in ids}
    assert len(first_runs) >= 2 and None not in first_runs, first_runs
