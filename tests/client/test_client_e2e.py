"""The client against a real ``cem serve`` (uvicorn, real worker processes) on 127.0.0.1:
submit, wait, download and verify, ``ph_curve`` equal to the file's observables, cancel,
list with paging, the async twin, the remote CLI, and the models against ``/openapi.json``.

The server runs with a bearer token, as a deployed one must. Every wait is bounded."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import h5py
import httpx
import numpy as np
import pytest

pytest.importorskip("cem_service")
pytest.importorskip("uvicorn")
pytest.importorskip("cem_core.examples")

import cem_client
from cem_client import AsyncCemClient, CemClient
from cem_core import example_case
from cem_core.examples import uniaxial
from real_service import token_server
from tests.vtk_xdmf import assert_opens_beside

HERE = Path(__file__).resolve().parent
CEM = Path(sys.executable).with_name("cem")
JOB_TIMEOUT = 300.0  # [s] a short case takes about 2 s warm; a cold Numba cache adds 30-90 s


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    yield from token_server(tmp_path_factory.mktemp("client-e2e"))


@pytest.fixture
def cem(server: Any) -> Iterator[CemClient]:
    with CemClient(server.url, token=server.token, timeout=30) as c:
        yield c


def short_case(name: str = "uniaxial-type1", duration: float = 0.35) -> dict[str, Any]:
    if name.startswith("uniaxial-type"):  # 24 discs: prepared, compressed from t = 0.23 s on
        return {**uniaxial(int(name[-1]), count=24), "duration": duration}
    return {**example_case(name), "duration": duration}


def long_case() -> dict[str, Any]:
    return short_case("rebound", 2.0)  # 80 000 steps: several seconds, time to cancel it


def observables(path: Path) -> tuple[np.ndarray, np.ndarray]:
    with h5py.File(path, "r") as f:
        return f["/observables/ph/height/value"][()], f["/observables/ph/load/value"][()]


class Recording(httpx.BaseTransport):
    """A real transport that records (method, path, status) and can cut one response."""

    def __init__(self, cut: str | None = None) -> None:
        self.inner = httpx.HTTPTransport()
        self.seen: list[tuple[str, str, int, dict[str, str]]] = []
        self.cut = cut

    def handle_request(self, request: httpx.Request) -> httpx.Response:
        r = self.inner.handle_request(request)
        self.seen.append((request.method, request.url.path, r.status_code, dict(request.headers)))
        if self.cut and request.url.path.endswith(self.cut):
            self.cut = None
            body = r.read()
            r.close()
            return httpx.Response(r.status_code, headers=r.headers, stream=_Halved(body))
        return r

    def close(self) -> None:
        self.inner.close()


class _Halved(httpx.SyncByteStream):
    def __init__(self, body: bytes) -> None:
        self.body = body

    def __iter__(self) -> Iterator[bytes]:
        yield self.body[: len(self.body) // 2]
        raise httpx.ReadError("connection dropped halfway")


def test_submit_wait_download_verify_and_ph_curve(cem: CemClient, tmp_path: Path) -> None:
    job = cem.submit(short_case())
    assert job.status in ("accepted", "running") and job.process_id == "cem-simulation"
    done = cem.wait(job.job_id, timeout=JOB_TIMEOUT, progress=False)
    assert done.status == "successful" and done.progress == 100
    manifest = cem.results.manifest(job.job_id)
    assert {"trajectory", "trajectory-xdmf", "ph-curve", "events", "summary"} <= set(manifest)
    path = cem.download(job.job_id, path=tmp_path)
    assert path.stat().st_size == manifest["trajectory"].size
    assert not list(tmp_path.glob("*.part*"))
    height, load = observables(path)
    curve = cem.ph_curve(job.job_id)
    np.testing.assert_array_equal(curve.height, height)
    np.testing.assert_array_equal(curve.load, load)
    assert curve.units["height"] == "cm" and curve.units["load"] == "dyn/cm"
    assert curve.peak is not None and curve.peak.load == pytest.approx(float(load.max()))
    assert cem.summary(job.job_id)["run"]["status"] == "complete"
    assert isinstance(cem.events(job.job_id), dict | list)
    xmf = cem.download(job.job_id, "trajectory-xdmf", tmp_path)
    assert xmf == path.with_suffix(".xmf")  # the default names make a pair
    assert_opens_beside(xmf)


def test_wait_follows_the_sse_stream(server: Any) -> None:
    rec = Recording()
    with CemClient(server.url, token=server.token, transport=rec) as cem:
        job = cem.submit(short_case())
        cem.wait(job.job_id, timeout=JOB_TIMEOUT, progress=False)
    streams = [s for m, p, s, _ in rec.seen if p.endswith("/events")]
    polls = [p for m, p, s, _ in rec.seen if p == f"/jobs/{job.job_id}"]
    assert streams == [200]
    assert len(polls) == 1  # the first look; everything else came on the stream


def test_interrupted_download_resumes_with_range_and_if_range(server: Any, tmp_path: Path):
    with CemClient(server.url, token=server.token) as cem:
        job = cem.submit(short_case())
        cem.wait(job.job_id, timeout=JOB_TIMEOUT, progress=False)
        whole = cem.download(job.job_id, path=tmp_path / "whole.h5").read_bytes()
    rec = Recording(cut="/results/trajectory")
    with CemClient(server.url, token=server.token, transport=rec) as cem:
        path = cem.download(job.job_id, path=tmp_path / "resumed.h5")
    assert path.read_bytes() == whole
    gets = [(s, h) for m, p, s, h in rec.seen if p.endswith("/results/trajectory")]
    assert [s for s, _ in gets] == [200, 206]
    assert gets[1][1]["range"] == f"bytes={len(whole) // 2}-"
    assert gets[1][1]["if-range"].startswith('"')  # the server's strong ETag


def test_cancel_a_running_job(cem: CemClient) -> None:
    job = cem.submit(long_case())
    deadline = time.monotonic() + JOB_TIMEOUT
    while cem.get(job.job_id).status == "accepted" and time.monotonic() < deadline:
        time.sleep(0.1)
    assert cem.cancel(job.job_id).status == "dismissed"
    with pytest.raises(cem_client.JobDismissed):
        cem.wait(job.job_id, timeout=JOB_TIMEOUT, progress=False)
    with pytest.raises(cem_client.Gone):
        cem.results.manifest(job.job_id)


def test_list_with_paging(server: Any, cem: CemClient) -> None:
    ids = {cem.submit(short_case(duration=0.001)).job_id for _ in range(3)}
    rec = Recording()
    with CemClient(server.url, token=server.token, transport=rec) as paged:
        listed = [j.job_id for j in paged.jobs(limit=2)]
    assert ids <= set(listed) and len(listed) == len(set(listed))
    pages = [p for m, p, s, _ in rec.seen if p == "/jobs"]
    assert len(pages) == -(-len(listed) // 2) >= 2  # ceil(n / 2) pages of two
    for job_id in ids:
        cem.wait(job_id, timeout=JOB_TIMEOUT, progress=False)
    assert ids <= {j.job_id for j in cem.jobs(status="successful", limit=100)}


def test_errors_of_a_real_server(server: Any, cem: CemClient) -> None:
    with pytest.raises(cem_client.InvalidCase) as info:
        cem.submit({"dt": -1})
    assert info.value.errors and all(
        e["field"].startswith("inputs.case") for e in info.value.errors
    )
    with pytest.raises(cem_client.NoSuchJob):
        cem.get("no-such-job")
    with CemClient(server.url, token="wrong") as anonymous, pytest.raises(cem_client.Unauthorized):
        anonymous.get("x")
    first = cem.submit(short_case(duration=0.001), idempotency_key="e2e-key")
    again = cem.submit(short_case(duration=0.001), idempotency_key="e2e-key")
    assert first.job_id == again.job_id


def test_async_client_end_to_end(server: Any, tmp_path: Path) -> None:
    import anyio

    async def flow() -> None:
        async with AsyncCemClient(server.url, token=server.token) as cem:
            job = await cem.submit(short_case())
            done = await cem.wait(job.job_id, timeout=JOB_TIMEOUT, progress=False)
            assert done.status == "successful"
            path = await cem.download(job.job_id, path=tmp_path)
            height, load = observables(path)
            curve = await cem.ph_curve(job.job_id)
            np.testing.assert_array_equal(curve.height, height)
            np.testing.assert_array_equal(curve.load, load)
            assert job.job_id in [j.job_id async for j in cem.jobs(limit=2)]
            slow = await cem.submit(long_case())
            assert (await cem.cancel(slow.job_id)).status == "dismissed"
            with pytest.raises(cem_client.JobDismissed):
                await cem.wait(slow.job_id, timeout=JOB_TIMEOUT, progress=False)

    anyio.run(flow)


def test_models_match_the_servers_openapi(server: Any) -> None:
    doc = httpx.get(server.url + "/openapi.json", timeout=30).json()
    schemas = doc["components"]["schemas"]

    def wire_names(model: type) -> set[str]:
        return {f.alias or name for name, f in model.model_fields.items()}

    status = schemas["StatusInfo"]
    assert set(status["properties"]) == wire_names(cem_client.Job)
    assert set(status.get("required", [])) <= wire_names(cem_client.Job)
    assert set(status["properties"]["status"]["enum"]) == {s.value for s in cem_client.JobStatus}
    assert set(schemas["JobList"]["properties"]) == wire_names(cem_client.JobList)
    assert set(schemas["ManifestEntry"]["properties"]) == wire_names(cem_client.OutputRef)
    assert set(schemas["Link"]["properties"]) <= wire_names(cem_client.Link)


def cli(*args: str, server: Any, timeout: float = JOB_TIMEOUT) -> subprocess.CompletedProcess:
    env = {"CEM_URL": server.url, "CEM_TOKEN": server.token}
    return subprocess.run(
        [str(CEM), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env={**server.env, **env},
        check=False,
    )


def test_remote_cli_end_to_end(server: Any, tmp_path: Path) -> None:
    out = tmp_path / "type1.h5"
    case = tmp_path / "type1.json"
    case.write_text(json.dumps(short_case()))
    done = cli("submit", str(case), "-o", str(out), server=server)
    assert done.returncode == 0, done.stderr
    job_id = done.stdout.strip()
    height, _load = observables(out)
    assert height.size > 0
    assert_opens_beside(out.with_suffix(".xmf"))
    fetched = cli("fetch", job_id, "-o", str(tmp_path / "again.h5"), server=server)
    assert fetched.returncode == 0, fetched.stderr
    assert fetched.stdout.split() == [str(tmp_path / "again.h5"), str(tmp_path / "again.xmf")]
    assert_opens_beside(tmp_path / "again.xmf")
    status = cli("status", job_id, "--json", server=server)
    assert status.returncode == 0 and json.loads(status.stdout)["status"] == "successful"
    listed = cli("jobs", "--limit", "3", server=server)
    assert listed.returncode == 0 and 1 <= len(listed.stdout.splitlines()) <= 3
    fetched = cli("fetch", job_id, "--output", "ph-curve", "-o", str(tmp_path), server=server)
    assert fetched.returncode == 0
    assert json.loads(Path(fetched.stdout.strip()).read_text())["units"]["load"] == "dyn/cm"
    assert "dismissed" in cli("cancel", job_id, server=server).stdout
    assert cli("status", "no-such-job", server=server).returncode == 1
    assert cli("submit", "uniaxial-type1", "--set", "dt=-1", server=server).returncode == 2
    assert cli("submit", "no-such-example", server=server).returncode == 2


def test_remote_uniaxial_example(server: Any, tmp_path: Path) -> None:
    """``examples/remote_uniaxial.py`` as users run it, with shortened runs."""
    script = HERE.parents[1] / "examples" / "remote_uniaxial.py"
    png = tmp_path / "uniaxial.png"
    done = subprocess.run(
        [sys.executable, str(script), server.url, "-o", str(png), "--duration", "1.08"],
        capture_output=True,
        text=True,
        timeout=3 * JOB_TIMEOUT,
        env={**server.env, "CEM_TOKEN": server.token},
        check=False,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    # each line gives the largest P with its unit; by 1.08 s only Type 2 (half the cohesion,
    # loaded from about 0.9 s, its peak after 0.1 cm) has passed its peak; Types 1 and 3,
    # loaded from about 0.83 s, still rise (their peaks come after about 0.3 cm)
    peaks = [line for line in done.stdout.splitlines() if ", peak P = " in line]
    assert len(peaks) == 3 and all("dyn/cm at H = " in line for line in peaks), done.stdout
    rising = ["(not reached: P has not fallen to 0.95 of it)" in line for line in peaks]
    assert rising == [True, False, True], done.stdout
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for t in (1, 2, 3):
        height, _ = observables(tmp_path / f"uniaxial-type{t}.h5")
        assert height.size > 0
