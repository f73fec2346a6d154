"""The Dask executor: ``cem serve --executor dask`` starts a ``LocalCluster(processes=True)``
(one worker process under a nanny); the job table stays the source of truth."""

from __future__ import annotations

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
        pid_file = dask_server.data_dir / "work" / f"{job_id}.1" / "dask_worker_pid"
        pid = int(
            wait_for(lambda: pid_file.exists() and pid_file.read_text(), 60, what="Dask worker pid")
        )
        wait_for(lambda: c.get(f"/jobs/{job_id}").json()["progress"] > 5, 60, what="progress")
        os.kill(pid, signal.SIGKILL)  # the nanny restarts the worker; the task is lost
        info = wait_status(c, job_id, ("successful", "failed"), timeout=120)
        assert info["status"] == "successful" and info["attempt"] == 2, info
        assert [a["outcome"] for a in attempts(dask_server, job_id)] == ["crashed", "successful"]
        download(c, job_id)
