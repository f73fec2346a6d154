"""The bearer token goes only to the origin the client was configured with (issue 28, item 6).

Two real HTTP servers on 127.0.0.1 serve the same fake service on two ports (two origins):
``home`` is the client's, and its manifest hrefs, ``next`` links and redirects name
``other``. Each server records the headers it received. Sync and async clients alike must
follow those links and send ``Authorization`` to ``home`` only."""

from __future__ import annotations

from collections.abc import Iterator

import httpx
import pytest

import cem_client
from cem_client import AsyncCemClient, CemClient, _base
from fake_ogc import FakeOGC
from loopback_http import LoopbackServer

TOKEN = "s3cret"
BEARER = f"Bearer {TOKEN}"


@pytest.fixture
def servers(fake: FakeOGC) -> Iterator[tuple[LoopbackServer, LoopbackServer]]:
    home, other = LoopbackServer(fake.handle), LoopbackServer(fake.handle)
    try:
        yield home, other
    finally:
        home.close()
        other.close()


@pytest.fixture
def anyio_backend() -> str:
    return "asyncio"


def finished(fake: FakeOGC) -> str:
    return fake.add_job([("successful", 100)]).id


def redirect(location: str) -> httpx.Response:
    return httpx.Response(307, headers={"Location": location})


def paths(server: LoopbackServer) -> list[str]:
    return [r.url.raw_path.decode() for r in server.requests]


def only_home_saw_the_token(home: LoopbackServer, other: LoopbackServer) -> None:
    assert home.requests and other.requests
    assert home.authorizations() == [BEARER] * len(home.requests)
    assert other.authorizations() == [None] * len(other.requests)


# --- hrefs of the results document on another origin ----------------------------------


def test_results_on_another_origin_are_fetched_without_the_token(fake, servers, tmp_path):
    home, other = servers
    fake.link_base = other.url
    job = finished(fake)
    with CemClient(home.url, token=TOKEN) as cem:
        path = cem.download(job, path=tmp_path)
        summary = cem.summary(job)
    assert path.read_bytes() == fake.trajectory and summary["job"] == job
    assert paths(other) == [f"/jobs/{job}/results/trajectory", f"/jobs/{job}/results/summary"]
    only_home_saw_the_token(home, other)


@pytest.mark.anyio
async def test_async_results_on_another_origin_are_fetched_without_the_token(
    fake, servers, tmp_path
):
    home, other = servers
    fake.link_base = other.url
    job = finished(fake)
    async with AsyncCemClient(home.url, token=TOKEN) as cem:
        path = await cem.download(job, path=tmp_path)
        summary = await cem.summary(job)
    assert path.read_bytes() == fake.trajectory and summary["job"] == job
    assert paths(other) == [f"/jobs/{job}/results/trajectory", f"/jobs/{job}/results/summary"]
    only_home_saw_the_token(home, other)


# --- next links to another origin -------------------------------------------------------


def test_next_pages_on_another_origin_are_fetched_without_the_token(fake, servers):
    home, other = servers
    fake.link_base = other.url
    made = [fake.add_job().id for _ in range(5)]
    with CemClient(home.url, token=TOKEN) as cem:
        listed = [j.job_id for j in cem.jobs(limit=2)]
    assert listed == made
    assert paths(home) == ["/jobs?limit=2"]
    assert paths(other) == ["/jobs?offset=2&limit=2", "/jobs?offset=4&limit=2"]
    only_home_saw_the_token(home, other)


@pytest.mark.anyio
async def test_async_next_pages_on_another_origin_are_fetched_without_the_token(fake, servers):
    home, other = servers
    fake.link_base = other.url
    made = [fake.add_job().id for _ in range(5)]
    async with AsyncCemClient(home.url, token=TOKEN) as cem:
        listed = [j.job_id async for j in cem.jobs(limit=2)]
    assert listed == made
    assert paths(other) == ["/jobs?offset=2&limit=2", "/jobs?offset=4&limit=2"]
    only_home_saw_the_token(home, other)


# --- redirects ----------------------------------------------------------------------------


def queue_redirects(fake: FakeOGC, home: LoopbackServer, other: LoopbackServer, job: str):
    """The trajectory redirects to ``other`` (a store elsewhere); the summary detours through
    ``other`` and back home; the job list redirects within ``home``."""
    trajectory, summary = f"/jobs/{job}/results/trajectory", f"/jobs/{job}/results/summary"
    fake.faults += [
        (trajectory, redirect(other.url + trajectory)),
        (summary, redirect(other.url + "/detour")),
        ("/detour", redirect(home.url + summary)),
        ("/jobs$", redirect("/jobs?limit=3")),
    ]
    return trajectory, summary


def check_redirects(home, other, trajectory: str, summary: str) -> None:
    assert paths(other) == [trajectory, "/detour"]
    assert paths(home).count(summary) == 2  # redirected away, then back home
    assert "/jobs?limit=3" in paths(home)
    only_home_saw_the_token(home, other)


def test_redirects_to_another_origin_drop_the_token(fake, servers, tmp_path):
    home, other = servers
    job = finished(fake)
    trajectory, summary = queue_redirects(fake, home, other, job)
    with CemClient(home.url, token=TOKEN) as cem:
        path = cem.download(job, path=tmp_path)
        assert cem.summary(job)["job"] == job
        assert [j.job_id for j in cem.jobs()] == [job]
    assert path.read_bytes() == fake.trajectory
    check_redirects(home, other, trajectory, summary)


@pytest.mark.anyio
async def test_async_redirects_to_another_origin_drop_the_token(fake, servers, tmp_path):
    home, other = servers
    job = finished(fake)
    trajectory, summary = queue_redirects(fake, home, other, job)
    async with AsyncCemClient(home.url, token=TOKEN) as cem:
        path = await cem.download(job, path=tmp_path)
        assert (await cem.summary(job))["job"] == job
        assert [j.job_id async for j in cem.jobs()] == [job]
    assert path.read_bytes() == fake.trajectory
    check_redirects(home, other, trajectory, summary)


def test_a_redirect_loop_is_a_connection_error():
    loop = LoopbackServer(lambda request: redirect("/jobs/x"))
    try:
        with CemClient(loop.url, token=TOKEN) as cem, pytest.raises(cem_client.APIConnectionError):
            cem.get("x")
    finally:
        loop.close()
    assert 1 < len(loop.requests) <= 21  # httpx's bound of 20 redirects


# --- what counts as the same origin --------------------------------------------------------


@pytest.mark.parametrize(
    ("url", "sent"),
    [
        ("http://cem.test/jobs", True),
        ("http://cem.test:80/jobs", True),  # the default port is the same origin
        ("http://CEM.test/jobs?x=1", True),  # host names are case-insensitive
        ("https://cem.test/jobs", False),  # another scheme, even an upgrade
        ("http://cem.test:8080/jobs", False),
        ("http://other.test/jobs", False),
        ("http://cem.test.other.test/jobs", False),
    ],
)
def test_same_origin_is_scheme_host_and_port(url, sent):
    creds = _base.OriginCredentials("http://cem.test/", TOKEN)
    request = httpx.Request("GET", url, headers={"Authorization": "Bearer copied"})
    creds.apply(request)
    assert request.headers.get("authorization") == (BEARER if sent else None)


def test_no_token_sends_no_authorization():
    request = httpx.Request("GET", "http://cem.test/jobs")
    _base.OriginCredentials("http://cem.test/", None).apply(request)
    assert "authorization" not in request.headers
