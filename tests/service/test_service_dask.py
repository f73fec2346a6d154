"""The Dask executor: ``cem serve --executor dask`` starts a ``LocalCluster(processes=True)``
(one worker process under a nanny); the job table stays the source of truth. An external
cluster is tested in ``test_service_dask_cluster.py``."""

from __future__ import annotations

import json
import os
import signal
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from cem_core import example_case
from svc_harness import (
    Server,
    attempts,
    datasets,
    direct_run,
    download,
    submit,
    wait_for,
    wait_status,
)

pytest.importorskip("distributed")


@pytest.fixture
def dask_server(server_factory: Callable[..., Server]) -> Server:
    return server_factory(args=["--executor", "dask", "--workers", "1"])


def test_dask_submit_download_equals_direct_run(dask_server: Server, tmp_path: Path) -> None:
    case = example_case("rebound")
    with dask_server.client() as c:
        job_id = submit(c, case).json()["jobID"]
        info = wait_status(c, job_id, ("successful", "failed"), timeout=120)
        assert info["status"] == "successful", info
        files = download(c, job_id)  # sizes and sha256 checked against the manifest
    (tmp_path / "svc.h5").write_bytes(files["trajectory"])
    direct_run(case, tmp_path / "direct.h5")
    ours, theirs = datasets(tmp_path / "svc.h5"), datasets(tmp_path / "direct.h5")
    assert ours.keys() == theirs.keys()
    for name in theirs:
        np.testing.assert_array_equal(ours[name], theirs[name], err_msg=name)


def test_killed_dask_worker_job_retried_on_attempt_2(dask_server: Server) -> None:
    case = example_case("rebound")
    case["duration"] = 1.0  # about 3 s
    with dask_server.client() as c:
        job_id = submit(c, case).json()["jobID"]
        marker = dask_server.data_dir / "work" / f"{job_id}.1" / "dask_task"
        text = wait_for(lambda: marker.exists() and marker.read_text(), 60, what="Dask task")
        pid = json.loads(text)["pid"]
        wait_for(lambda: c.get(f"/jobs/{job_id}").json()["progress"] > 5, 60, what="progress")
        os.kill(pid, signal.SIGKILL)  # the nanny restarts the worker, Dask reruns the task
        info = wait_status(c, job_id, ("successful", "failed"), timeout=120)
        assert info["status"] == "successful" and info["attempt"] == 2, info
        assert [a["outcome"] for a in attempts(dask_server, job_id)] == ["crashed", "successful"]
        download(c, job_id)


def test_a_rerun_of_an_attempt_reports_the_lost_worker_instead_of_running(tmp_path: Path) -> None:
    """What the scheduler's silent rerun of a task gets (no Dask needed: a direct call)."""
    from cem_service.dask_executor import MARKER, run_attempt

    work = tmp_path / "job.1"
    work.mkdir()
    spec = {"job_id": "job", "attempt": 1, "work_dir": str(work)}  # enough: nothing runs
    first = {"worker": "tcp://127.0.0.1:1234", "host": "node7", "pid": 4242}
    (work / MARKER).write_text(json.dumps(first))
    lost = run_attempt(spec, {})
    assert lost["status"] == "crashed" and lost["failure"] == "dask_worker_lost", lost
    assert "tcp://127.0.0.1:1234" in lost["message"] and "pid 4242" in lost["message"]
    assert sorted(p.name for p in work.iterdir()) == [MARKER]  # no worker was started

    ended = {"status": "failed", "failure": "invalid_case", "message": "bad"}
    (work / "outcome.json").write_text(json.dumps(ended))
    assert run_attempt(spec, {}) == ended  # the first run had ended: only its answer was lost


def test_a_discarded_attempt_does_not_run(tmp_path: Path) -> None:
    from cem_service.dask_executor import run_attempt

    work = tmp_path / "job.1"  # removed by the supervisor before the task started
    out = run_attempt({"job_id": "job", "attempt": 1, "work_dir": str(work)}, {})
    assert out["status"] == "cancelled" and not work.exists(), out
