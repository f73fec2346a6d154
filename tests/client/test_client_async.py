"""The async twin against the same fake server: every flow of the sync client."""

from __future__ import annotations

import hashlib
import json

import httpx
import pytest

import cem_client
from cem_client import AsyncCemClient
from fake_ogc import BASE, problem

pytestmark = pytest.mark.anyio


@pytest.fixture
def anyio_backend():
    return "asyncio"


async def test_submit_wait_download_and_curve(fake, sleeps, tmp_path):
    fake.cut_first_download = True
    async with AsyncCemClient(BASE, token="t", transport=fake.transport()) as cem:
        job = await cem.submit({"n": 1})
        done = await cem.wait(job.job_id, progress=False)
        path = await cem.download(job.job_id, path=tmp_path)
        h5, xmf = await cem.download_trajectory(job.job_id, tmp_path / "pair.h5")
        alone = await cem.download(job.job_id, "trajectory-xdmf", tmp_path)
        curve = await cem.ph_curve(job.job_id)
        summary = await cem.summary(job.job_id)
        events = await cem.events(job.job_id)
    assert done.status == "successful"
    assert path.read_bytes() == fake.trajectory
    assert h5.read_bytes() == fake.trajectory and b"pair.h5:/particles" in xmf.read_bytes()
    assert alone == path.with_suffix(".xmf") and f"{path.name}:/".encode() in alone.read_bytes()
    ranged = [r for r in fake.requests if "range" in r.headers]
    assert ranged[0].headers["if-range"] == '"v1"'
    assert curve.peak.load == 5.0e6 and summary["steps"] == 10 and events
    assert all(r.headers["authorization"] == "Bearer t" for r in fake.requests)
    polls = [r for r in fake.requests if r.url.path == f"/jobs/{job.job_id}"]
    assert any("if-none-match" in r.headers for r in polls)


async def test_wait_uses_sse(fake, sleeps):
    fake.sse = True
    job = fake.add_job()
    async with AsyncCemClient(BASE, transport=fake.transport()) as cem:
        assert (await cem.wait(job.id, progress=False)).progress == 100
    assert sleeps == []


async def test_resume_from_partial_file(fake, tmp_path):
    job = fake.add_job([("successful", 100)])
    (tmp_path / "r.h5.part").write_bytes(fake.trajectory[:4000])
    sha = hashlib.sha256(fake.trajectory).hexdigest()
    (tmp_path / "r.h5.part.json").write_text(json.dumps({"sha256": sha, "validator": '"v1"'}))
    async with AsyncCemClient(BASE, transport=fake.transport()) as cem:
        path = await cem.download(job.id, path=tmp_path / "r.h5")
    assert path.read_bytes() == fake.trajectory
    assert fake.requests[-1].headers["range"] == "bytes=4000-"


async def test_retries_keep_one_idempotency_key_and_honour_retry_after(fake, sleeps):
    fake.faults.append(("/processes", problem(429, "slow", headers={"Retry-After": "1.5"})))
    fake.faults.append(("/processes", httpx.ConnectError("refused")))
    async with AsyncCemClient(BASE, transport=fake.transport()) as cem:
        await cem.submit({"n": 1})
    keys = {r.headers["idempotency-key"] for r in fake.requests}
    assert len(fake.requests) == 3 and len(keys) == 1
    assert sleeps[0] == 1.5 and 0.5 <= sleeps[1] <= 1.0


async def test_gives_up_after_max_retries(fake, sleeps):
    for _ in range(2):
        fake.faults.append(("/jobs", problem(502, "bad gateway")))
    async with AsyncCemClient(BASE, transport=fake.transport(), max_retries=1) as cem:
        with pytest.raises(cem_client.ServerError):
            await cem.get("job0000")
    assert len(fake.requests) == 2


async def test_list_pages_cancel_and_errors(fake):
    for _ in range(5):
        fake.add_job([("running", 1)])
    async with AsyncCemClient(BASE, transport=fake.transport()) as cem:
        ids = [job.job_id async for job in cem.jobs(limit=2)]
        assert len(ids) == 5
        assert (await cem.cancel(ids[0])).status == "dismissed"
        with pytest.raises(cem_client.JobDismissed):
            await cem.wait(ids[0], progress=False)
        with pytest.raises(cem_client.NoSuchJob):
            await cem.get("nope")
