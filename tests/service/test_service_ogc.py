"""OGC API - Processes - Part 1 on a real server: the job-list filters (``datetime``,
``minDuration``, ``maxDuration``), 400 for every invalid query parameter, ``Prefer:
respond-async`` answered with ``Preference-Applied``, and an absolute ``Location``."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from datetime import UTC, datetime, timedelta, timezone
from typing import Any

import httpx
import pytest

from cem_core import example_case
from svc_harness import Server, submit, wait_for, wait_status

PROBLEM = "application/problem+json"
INVALID = "http://www.opengis.net/def/exceptions/ogcapi-common-1/1.0/invalid-parameter-value"


@pytest.fixture(scope="module")
def idle(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    """No job slots: every job stays accepted."""
    s = Server(
        tmp_path_factory.mktemp("ogc-idle"),
        env={"CEM_WORKERS": "0", "CEM_MAX_ACTIVE_JOBS_PER_OWNER": "50"},
    ).start()
    yield s
    s.stop()


def ids(r: httpx.Response) -> list[str]:
    assert r.status_code == 200, r.text
    return [j["jobID"] for j in r.json()["jobs"]]


def parse(stamp: str) -> datetime:
    return datetime.fromisoformat(stamp)


def iso(t: datetime) -> str:
    return t.astimezone(UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def bad_parameter(r: httpx.Response, field: str) -> dict[str, Any]:
    assert r.status_code == 400, r.text
    assert r.headers["content-type"].startswith(PROBLEM)
    doc = r.json()
    assert doc["type"] == INVALID and doc["status"] == 400
    assert any(field in e["field"] for e in doc["errors"]), doc
    return doc


def test_datetime_selects_jobs_by_created(idle: Server) -> None:
    with idle.client() as c:
        jobs = []
        for _ in range(3):
            jobs.append(submit(c, example_case("rebound")).json())
            time.sleep(0.05)  # distinct created times at the milliseconds shown
        (a, b, d) = (j["jobID"] for j in jobs)
        t = [j["created"] for j in jobs]
        assert ids(c.get("/jobs", params={"datetime": t[1]})) == [b]
        assert ids(c.get("/jobs", params={"datetime": f"{t[0]}/{t[1]}"})) == [b, a]
        assert ids(c.get("/jobs", params={"datetime": f"../{t[0]}"}))[:1] == [a]
        assert ids(c.get("/jobs", params={"datetime": f"{t[2]}/.."})) == [d]
        assert ids(c.get("/jobs", params={"datetime": f"{t[2]}/"})) == [d]
        later = iso(parse(t[2]) + timedelta(seconds=1))
        assert ids(c.get("/jobs", params={"datetime": f"{later}/.."})) == []
        # the same instant in another offset is the same instant
        plus2 = parse(t[1]).astimezone(timezone(timedelta(hours=2)))
        assert ids(c.get("/jobs", params={"datetime": plus2.isoformat()})) == [b]
        # paging keeps the filter: two pages of one, then none
        page = c.get("/jobs", params={"datetime": f"{t[0]}/{t[2]}", "limit": 2}).json()
        assert [j["jobID"] for j in page["jobs"]] == [d, b]
        nxt = next(link["href"] for link in page["links"] if link["rel"] == "next")
        last = c.get(nxt).json()
        assert [j["jobID"] for j in last["jobs"]] == [a]
        assert not [link for link in last["links"] if link["rel"] == "next"]
        for job_id in (a, b, d):
            c.delete(f"/jobs/{job_id}")


@pytest.mark.parametrize(
    "value",
    [
        "yesterday",
        "2026-01-01T00:00:00",
        "../..",
        "/",
        "2026-02-01T00:00:00Z/2026-01-01T00:00:00Z",
        "2026-13-01T00:00:00Z",
    ],
)
def test_a_bad_datetime_is_400(idle: Server, value: str) -> None:
    with idle.client() as c:
        bad_parameter(c.get("/jobs", params={"datetime": value}), "datetime")


@pytest.mark.parametrize(
    ("params", "field"),
    [
        ({"limit": "0"}, "limit"),
        ({"limit": "ten"}, "limit"),
        ({"limit": "1001"}, "limit"),
        ({"processID": "other"}, "processID"),
        ({"type": "workflow"}, "type"),
        ({"minDuration": "-1"}, "minDuration"),
        ({"maxDuration": "1.5"}, "maxDuration"),
        ({"minDuration": "5", "maxDuration": "2"}, "minDuration"),
        ({"status": "lost"}, "status"),
        ({"page": "not-a-cursor"}, "page"),
    ],
)
def test_invalid_query_parameters_are_400(idle: Server, params: dict[str, str], field: str) -> None:
    with idle.client() as c:
        r = c.get("/jobs", params=params)
        if field == "page":  # a forged cursor: 400, named in the detail
            assert r.status_code == 400 and "page" in r.json()["detail"], r.text
            return
        bad_parameter(r, field)


def test_a_bad_path_or_header_parameter_is_400(idle: Server) -> None:
    with idle.client() as c:
        r = submit(c, example_case("rebound"), **{"Idempotency-Key": "k" * 300})
        bad_parameter(r, "idempotency-key")
        job_id = submit(c, example_case("rebound")).json()["jobID"]
        r = c.get(f"/jobs/{job_id}/results/trajectory", params={"f": "NOT valid"})
        bad_parameter(r, "f")
        c.delete(f"/jobs/{job_id}")


def test_openapi_documents_400_not_422_for_parameters(idle: Server) -> None:
    with idle.client() as c:
        doc = c.get("/openapi.json").json()
    jobs = doc["paths"]["/jobs"]["get"]
    names = {p["name"] for p in jobs["parameters"]}
    assert {"datetime", "minDuration", "maxDuration"} <= names
    assert "400" in jobs["responses"] and "422" not in jobs["responses"]
    execute = doc["paths"]["/processes/{processID}/execution"]["post"]
    assert {"400", "422"} <= set(execute["responses"])


def test_prefer_respond_async_is_applied_and_location_is_absolute(idle: Server) -> None:
    case = example_case("rebound")
    with idle.client() as c:
        plain = submit(c, case)
        assert plain.status_code == 201 and "preference-applied" not in plain.headers
        job_id = plain.json()["jobID"]
        assert plain.headers["location"] == f"{idle.url}/jobs/{job_id}"
        assert c.get(plain.headers["location"]).json()["jobID"] == job_id
        for prefer in ("respond-async", "wait=10, respond-async", "Respond-Async; x=1"):
            r = submit(c, case, Prefer=prefer)
            assert r.headers.get("preference-applied") == "respond-async", prefer
            c.delete(f"/jobs/{r.json()['jobID']}")
        r = submit(c, case, Prefer="wait=10")  # synchronous execution is not offered
        assert r.status_code == 201 and "preference-applied" not in r.headers
        c.delete(f"/jobs/{r.json()['jobID']}")
        with httpx.Client(base_url=idle.url.replace("127.0.0.1", "localhost")) as by_name:
            r = submit(by_name, case)
            assert r.headers["location"].startswith(f"http://localhost:{idle.port}/jobs/")
            by_name.delete(f"/jobs/{r.json()['jobID']}")
        c.delete(f"/jobs/{job_id}")


def test_accepted_jobs_have_no_duration(idle: Server) -> None:
    with idle.client() as c:
        job_id = submit(c, example_case("rebound")).json()["jobID"]
        assert job_id in ids(c.get("/jobs"))
        assert job_id not in ids(c.get("/jobs", params={"minDuration": 0}))
        assert job_id not in ids(c.get("/jobs", params={"maxDuration": 10**6}))
        assert job_id not in ids(c.get("/jobs", params={"minDuration": 0, "status": "accepted"}))
        c.delete(f"/jobs/{job_id}")


def _duration(info: dict[str, Any]) -> float:
    return (parse(info["finished"]) - parse(info["started"])).total_seconds()


def test_durations_select_running_and_finished_jobs(server_factory: Any) -> None:
    """A finished job by finished - started, a running one by now - started; the bounds
    are whole seconds, inclusive."""
    server = server_factory(env={"CEM_WORKERS": "1"})
    with server.client() as c:
        quick = submit(c, example_case("rebound")).json()["jobID"]
        done = wait_status(c, quick, ("successful",), timeout=600)
        d = _duration(done)
        lo, hi = math.floor(d), math.ceil(d)
        if hi - d > 0.01 and d - lo > 0.01:  # clear of the ms rounding of the timestamps
            assert quick in ids(c.get("/jobs", params={"minDuration": lo}))
            assert quick not in ids(c.get("/jobs", params={"minDuration": hi}))
            assert quick in ids(c.get("/jobs", params={"maxDuration": hi}))
            assert quick not in ids(c.get("/jobs", params={"maxDuration": lo}))
            assert quick in ids(c.get("/jobs", params={"minDuration": lo, "maxDuration": hi}))
        long_case = example_case("rebound")
        long_case["duration"] = 30.0  # 1.2 million steps: runs until dismissed
        slow = submit(c, long_case).json()["jobID"]
        info = wait_status(c, slow, ("running",), timeout=120)
        started = parse(info["started"])
        wait_for(
            lambda: (datetime.now(UTC) - started).total_seconds() > 1.2,
            30,
            what="a second of running",
        )
        running = {"status": "running"}
        assert slow in ids(c.get("/jobs", params={**running, "minDuration": 1}))
        assert slow not in ids(c.get("/jobs", params={**running, "maxDuration": 0}))
        assert slow in ids(c.get("/jobs", params={"minDuration": 1}))
        assert slow not in ids(c.get("/jobs", params={"minDuration": 10**6}))
        c.delete(f"/jobs/{slow}")
        wait_status(c, slow, ("dismissed",), timeout=60)
