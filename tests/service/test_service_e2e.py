"""End to end on a real server and real worker processes: results equal a direct run, a
SIGKILLed worker is retried once, cancellation, resource limits, SSE (out of memory and a
full disk: test_service_faults.py)."""

from __future__ import annotations

import json
import os
import signal
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import h5py
import httpx
import numpy as np
import pytest

import cem_core.results
from cem_core import example_case
from cem_core.examples import uniaxial
from svc_harness import (
    Server,
    attempts,
    chain_case,
    datasets,
    direct_run,
    download,
    submit,
    wait_for,
    wait_status,
)


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    s = Server(
        tmp_path_factory.mktemp("e2e"),
        env={"CEM_WORKERS": "2", "CEM_MAX_ATTEMPTS": "2", "CEM_RETRY_BACKOFF_S": "0.2"},
    ).start()
    yield s
    s.stop()


@pytest.fixture(scope="module")
def client(server: Server) -> Iterator[httpx.Client]:
    with server.client() as c:
        yield c


def ph_case() -> dict[str, Any]:
    # Type 1 on 24 discs: prepared, self-standing and compressed for 0.12 s in 14,000 steps
    return {**uniaxial(1, count=24), "duration": 0.35}


def long_case(seconds_of_flight: float = 1.0) -> dict[str, Any]:
    case = example_case("rebound")
    case["duration"] = seconds_of_flight  # 40 000 steps, about 3 s of wall time
    return case


def worker_pid(server: Server, job_id: str, attempt: int) -> int:
    path = server.data_dir / "work" / f"{job_id}.{attempt}" / "pid"
    return int(wait_for(lambda: path.exists() and path.read_text(), 60, what="worker pid"))


def test_results_equal_a_direct_run(server: Server, client: httpx.Client, tmp_path: Path) -> None:
    case = ph_case()
    job_id = submit(client, case).json()["jobID"]
    statuses = []
    with client.stream("GET", f"/jobs/{job_id}/events", timeout=120) as r:
        assert r.headers["content-type"].startswith("text/event-stream")
        event = None
        for line in r.iter_lines():
            if line.startswith("event:"):
                event = line.split(":", 1)[1].strip()
            elif line.startswith("data:") and event == "status":
                statuses.append(json.loads(line.split(":", 1)[1])["status"])
    assert statuses[-1] == "successful" and set(statuses) <= {"accepted", "running", "successful"}
    files = download(client, job_id)
    (tmp_path / "svc.h5").write_bytes(files["trajectory"])
    direct_run(case, tmp_path / "direct.h5")
    ours, theirs = datasets(tmp_path / "svc.h5"), datasets(tmp_path / "direct.h5")
    assert ours.keys() == theirs.keys()
    for name in theirs:
        np.testing.assert_array_equal(ours[name], theirs[name], err_msg=name)
    ph = json.loads(files["ph-curve"])
    with h5py.File(tmp_path / "direct.h5") as f:
        np.testing.assert_array_equal(ph["load"], f["observables/ph/load/value"][()])
        np.testing.assert_array_equal(ph["height"], f["observables/ph/height/value"][()])
        assert f.attrs["status"] == "complete"
        n_breaks = f["events/breaks/step"].shape[0]
    assert (ph["units"]["load"], ph["units"]["stress"]) == ("dyn/cm", "dyn/cm^2")
    with cem_core.results.open(tmp_path / "direct.h5") as res:
        curve = res.stress_strain()
    assert curve is not None and ph["specimen"] == {"width": curve.width, "height": curve.height}
    np.testing.assert_array_equal(ph["stress"], curve.stress)
    np.testing.assert_array_equal(ph["strain"], curve.strain)
    assert ph["strength"]["ucs"] == curve.ucs and ph["strength"]["e50"] == curve.e50
    assert json.loads(files["events"])["count"] == n_breaks
    # the sidecar names the trajectory as it is served, the name the client saves it under
    assert f">{job_id}-trajectory.h5:/particles".encode() in files["trajectory-xdmf"]
    for output, name in (("trajectory", "trajectory.h5"), ("trajectory-xdmf", "trajectory.xmf")):
        served = client.head(f"/jobs/{job_id}/results/{output}")
        assert f'filename="{job_id}-{name}"' in served.headers["content-disposition"]
    summary = json.loads(files["summary"])
    assert summary["provenance"] and "dt_margin" in summary and "wall_time_s" in summary
    csv = client.get(f"/jobs/{job_id}/results/ph-curve", headers={"Accept": "text/csv"})
    assert csv.headers["content-type"].startswith("text/csv")
    header = "time [s],height [cm],load [dyn/cm],strain [1],stress [dyn/cm^2]"
    assert csv.text.splitlines()[0] == header


def test_trajectory_range_and_etag(client: httpx.Client) -> None:
    job_id = submit(client, example_case("rebound")).json()["jobID"]
    wait_status(client, job_id, ("successful",))
    href = f"/jobs/{job_id}/results/trajectory"
    full = client.get(href)
    etag = full.headers["etag"]
    assert client.get(href, headers={"If-None-Match": etag}).status_code == 304
    part = client.get(href, headers={"Range": "bytes=10-109", "If-Range": etag})
    assert part.status_code == 206 and part.content == full.content[10:110]
    assert client.head(href).headers["content-length"] == str(len(full.content))


def test_sigkill_worker_mid_job_completes_on_attempt_2(
    server: Server, client: httpx.Client
) -> None:
    job_id = submit(client, long_case()).json()["jobID"]
    pid = worker_pid(server, job_id, 1)
    wait_for(lambda: client.get(f"/jobs/{job_id}").json()["progress"] > 5, 60, what="progress")
    os.kill(pid, signal.SIGKILL)
    info = wait_status(client, job_id, ("successful", "failed"), timeout=120)
    assert info["status"] == "successful" and info["attempt"] == 2, info
    assert [a["outcome"] for a in attempts(server, job_id)] == ["crashed", "successful"]
    files = download(client, job_id)  # sha256 checked against the manifest
    assert files["trajectory"][:8] == b"\x89HDF\r\n\x1a\n"
    assert not (server.data_dir / "results" / job_id / "1").exists()


def test_cancel_running_job(server: Server, client: httpx.Client) -> None:
    job_id = submit(client, long_case(3.0)).json()["jobID"]
    pid = worker_pid(server, job_id, 1)
    wait_status(client, job_id, ("running",))
    r = client.delete(f"/jobs/{job_id}")
    assert r.status_code == 200 and r.json()["status"] == "dismissed"

    def gone() -> bool:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        return False

    wait_for(gone, 10, what="worker exit")  # cancel file -> RunCancelled between chunks
    wait_for(
        lambda: attempts(server, job_id)[0]["outcome"] == "cancelled", 10, what="attempt closed"
    )
    assert client.get(f"/jobs/{job_id}").json()["status"] == "dismissed"
    assert client.get(f"/jobs/{job_id}/results").status_code == 410


@pytest.mark.parametrize(
    "limit, case, failure",
    [
        ("CEM_LIMIT_OUTPUT_BYTES=50000", "ph", "output_size_limit"),  # a 240 kB trajectory
        ("CEM_LIMIT_CPU_S=2", "chain", "cpu_time_limit"),  # several seconds of CPU
    ],
)
def test_resource_limits_fail_the_job_naming_the_limit(
    server_factory: Callable[..., Server], tmp_path: Path, limit: str, case: str, failure: str
) -> None:
    name, value = limit.split("=")
    limited = server_factory(data_dir=tmp_path / "limits", env={name: value})
    doc = ph_case()
    if case == "chain":  # 2000 bonded discs for 40,000 steps (over 10 s of CPU), a small file
        doc = chain_case(2000, 1.0, every=100_000)
    with limited.client() as c:
        info = wait_status(c, submit(c, doc).json()["jobID"], ("failed", "successful"), timeout=120)
    assert (info["status"], info["failure"], info["attempt"]) == ("failed", failure, 1), info
    assert info["message"].startswith(failure)
