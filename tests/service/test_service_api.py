"""The HTTP contract on a real server with no job slots (``CEM_WORKERS=0``): nothing runs, so
every job stays ``accepted`` and each answer is deterministic."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from cem_core import example_case
from svc_harness import Server, submit

pytest.importorskip("cem_core.examples")

PROBLEM = "application/problem+json"
OGC = "http://www.opengis.net/def/exceptions/ogcapi-processes-1/1.0/"


def make_token(data_dir: Path, owner: str) -> str:
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "cem_service",
            "token",
            "create",
            "--owner",
            owner,
            "--data-dir",
            str(data_dir),
        ],
        check=True,
        capture_output=True,
        text=True,
        timeout=60,
    )
    return out.stdout.strip()


@pytest.fixture(scope="module")
def api(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    data = tmp_path_factory.mktemp("api")
    tokens = {who: make_token(data, who) for who in ("alice", "bob", "carol")}
    server = Server(
        data,
        env={
            "CEM_WORKERS": "0",
            "CEM_MAX_BODY_BYTES": "200000",
            "CEM_MAX_ACTIVE_JOBS_PER_OWNER": "3",
            "CEM_MAX_ELEMENT_STEPS": "50000000",
        },
    ).start()
    clients = {who: server.client(t) for who, t in tokens.items()}
    yield {"server": server, "tokens": tokens, **clients}
    for c in clients.values():
        c.close()
    server.stop()


@pytest.fixture
def case() -> dict[str, Any]:
    return example_case("rebound")


def problem(r: httpx.Response, status: int) -> dict[str, Any]:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith(PROBLEM)
    doc = r.json()
    assert doc["status"] == status and doc["type"] and doc["title"]
    return doc


def test_landing_conformance_and_process_description(api: dict[str, Any]) -> None:
    c = api["alice"]
    rels = {link["rel"] for link in c.get("/").json()["links"]}
    assert {"service-desc", "self"} <= rels
    assert any(u.endswith("/conf/core") for u in c.get("/conformance").json()["conformsTo"])
    desc = c.get("/processes/cem-simulation").json()
    schema = desc["inputs"]["case"]["schema"]
    assert "dt" in schema["properties"] and "duration" in schema["properties"]
    assert desc["jobControlOptions"] == ["async-execute", "dismiss"]
    assert set(desc["outputs"]) == {
        "trajectory",
        "trajectory-xdmf",
        "ph-curve",
        "events",
        "summary",
        "snapshot",
    }
    problem(c.get("/processes/nope"), 404)
    assert c.get("/health").json() == {"status": "ok"}
    assert c.get("/ready").status_code == 200


def test_submit_status_etag_and_list(api: dict[str, Any], case: dict[str, Any]) -> None:
    c = api["carol"]
    r = submit(c, case)
    assert r.status_code == 201, r.text
    info = r.json()
    assert r.headers["location"] == f"{api['server'].url}/jobs/{info['jobID']}"
    assert info["status"] == "accepted" and info["type"] == "process"
    g = c.get(r.headers["location"])
    assert g.status_code == 200 and g.headers["etag"]
    assert (
        c.get(r.headers["location"], headers={"If-None-Match": g.headers["etag"]}).status_code
        == 304
    )
    assert problem(c.get(f"/jobs/{info['jobID']}/results"), 404)["type"] == OGC + "result-not-ready"
    ids = [info["jobID"], submit(c, case).json()["jobID"]]
    page = c.get("/jobs", params={"limit": 1, "status": "accepted"}).json()
    assert len(page["jobs"]) == 1
    nxt = next(link["href"] for link in page["links"] if link["rel"] == "next")
    page2 = c.get(nxt).json()
    assert {page["jobs"][0]["jobID"], page2["jobs"][0]["jobID"]} == set(ids)
    assert c.get("/jobs", params={"status": "running"}).json()["jobs"] == []
    for job_id in ids:  # dismiss while queued: at once, and the job stays visible
        d = c.delete(f"/jobs/{job_id}")
        assert d.status_code == 200 and d.json()["status"] == "dismissed"
        assert c.get(f"/jobs/{job_id}").json()["status"] == "dismissed"
    gone = c.delete(f"/jobs/{ids[0]}")  # a finished (dismissed) job is removed
    assert gone.status_code == 200 and gone.json()["status"] == "dismissed"
    problem(c.get(f"/jobs/{ids[0]}"), 404)
    problem(c.get("/jobs", params={"status": "bogus"}), 400)


def test_auth_owner_isolation(api: dict[str, Any], case: dict[str, Any]) -> None:
    server: Server = api["server"]
    with server.client() as anon, server.client("cem_wrong") as wrong:
        doc = problem(submit(anon, case), 401)
        assert "Bearer" in submit(anon, case).headers["www-authenticate"]
        problem(wrong.get("/jobs"), 401)
    job_id = submit(api["alice"], case).json()["jobID"]
    doc = problem(api["bob"].get(f"/jobs/{job_id}"), 404)
    assert doc["type"] == OGC + "no-such-job"
    problem(api["bob"].delete(f"/jobs/{job_id}"), 404)
    problem(api["bob"].get(f"/jobs/{job_id}/results/trajectory"), 404)
    assert job_id not in json.dumps(api["bob"].get("/jobs").json())
    api["alice"].delete(f"/jobs/{job_id}")


@pytest.mark.parametrize(
    "mutate, field",
    [
        (lambda c: c.update(dt=float("nan")), "dt"),
        (lambda c: c.update(bogus_field=1), "bogus_field"),
        (lambda c: c.update(dt=-1.0), "dt"),
    ],
)
def test_invalid_case_names_the_field(
    api: dict[str, Any], case: dict[str, Any], mutate: Any, field: str
) -> None:
    mutate(case)
    body = json.dumps({"inputs": {"case": case}})  # json.dumps writes NaN as a bare NaN
    r = api["alice"].post(
        "/processes/cem-simulation/execution",
        content=body,
        headers={"content-type": "application/json"},
    )
    doc = problem(r, 422)
    assert any(field in e["field"] for e in doc["errors"]), doc
    # the detail names the fields as the errors do, by their path in the body
    assert doc["detail"] == "; ".join(f"{e['field']}: {e['message']}" for e in doc["errors"])


def test_negative_radius(api: dict[str, Any], case: dict[str, Any]) -> None:
    elements = case["elements"]
    if not isinstance(elements, list):
        pytest.skip("example uses a generator")
    elements[0]["r"] = -1.0
    doc = problem(submit(api["alice"], case), 422)
    assert any("elements" in e["field"] and "r" in e["field"] for e in doc["errors"]), doc


def test_generator_sizes_not_a_list(api: dict[str, Any], case: dict[str, Any]) -> None:
    """The cost precheck reads a generator's sizes before validation: a number there (found
    by schemathesis) is a 422 naming the field, not a 500."""
    case["elements"] = {"generator": "slope", "x0": 0.0, "x1": 10.0, "height": 5.0, "sizes": 0.3}
    doc = problem(submit(api["alice"], case), 422)
    assert any("sizes" in e["field"] for e in doc["errors"]), doc


def test_oversized_case_names_the_limit(api: dict[str, Any], case: dict[str, Any]) -> None:
    case["duration"] = float(case["duration"]) * 1e6
    doc = problem(submit(api["alice"], case), 422)
    assert doc["limit"] == "max_element_steps" and doc["requested"] > doc["allowed"]


def test_body_too_large(api: dict[str, Any]) -> None:
    r = api["alice"].post(
        "/processes/cem-simulation/execution",
        content=b'{"inputs": {"case": {"x": "' + b"a" * 300_000 + b'"}}}',
        headers={"content-type": "application/json"},
    )
    problem(r, 413)


def test_too_many_active_jobs(api: dict[str, Any], case: dict[str, Any]) -> None:
    c = api["bob"]
    ids = [submit(c, case).json()["jobID"] for _ in range(3)]
    r = submit(c, case)
    doc = problem(r, 429)
    assert int(r.headers["retry-after"]) > 0 and doc["limit"] == "max_active_jobs_per_owner"
    for job_id in ids:
        c.delete(f"/jobs/{job_id}")
    assert submit(c, case).status_code == 201  # dismissed jobs no longer count


def test_idempotent_replay(api: dict[str, Any], case: dict[str, Any]) -> None:
    c = api["alice"]
    first = submit(c, case, **{"Idempotency-Key": "k-1"})
    again = submit(c, case, **{"Idempotency-Key": "k-1"})
    assert first.status_code == again.status_code == 201
    assert first.json()["jobID"] == again.json()["jobID"]
    assert again.headers.get("idempotent-replayed") == "true"
    other = dict(case, duration=float(case["duration"]) / 2)
    problem(submit(c, other, **{"Idempotency-Key": "k-1"}), 422)
    c.delete(f"/jobs/{first.json()['jobID']}")


def test_streamed_body_too_large(api: dict[str, Any]) -> None:
    def chunks() -> Iterator[bytes]:
        yield b'{"inputs": {"case": {"x": "'
        for _ in range(30):
            yield b"a" * 10_000
        yield b'"}}}'

    r = api["alice"].post(
        "/processes/cem-simulation/execution",
        content=chunks(),
        headers={"content-type": "application/json"},
    )
    problem(r, 413)


def test_revoking_the_last_token_does_not_turn_authentication_off(
    tmp_path: Path, case: dict[str, Any]
) -> None:
    """The mode is fixed when the server starts: with its only token revoked, the server
    answers 401 to that token and to no token, and never runs a job as the anonymous owner."""
    token = make_token(tmp_path, "dave")
    server = Server(tmp_path, env={"CEM_WORKERS": "0"}).start()
    try:
        with server.client(token) as dave, server.client() as anon:
            assert submit(dave, case).status_code == 201
            subprocess.run(
                [sys.executable, "-m", "cem_service", "token", "revoke", "--owner", "dave",
                 "--data-dir", str(tmp_path)],
                check=True, capture_output=True, text=True, timeout=60,
            )  # fmt: skip
            for _ in range(100):  # the token list is re-read every 2 s
                if dave.get("/jobs").status_code == 401:
                    break
                time.sleep(0.1)
            problem(dave.get("/jobs"), 401)
            problem(submit(anon, case), 401)
            problem(anon.get("/jobs"), 401)
    finally:
        server.stop()


def test_refuses_non_loopback_bind_without_tokens(tmp_path: Path) -> None:
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "cem_service",
            "serve",
            "--host",
            "0.0.0.0",
            "--port",
            "1",
            "--data-dir",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 2 and "no bearer token" in out.stderr


@pytest.mark.parametrize(
    ("auth", "message"),
    [("none", "without authentication"), ("sometimes", "CEM_AUTH must be")],
)
def test_the_auth_mode_is_checked_at_start_up(tmp_path: Path, auth: str, message: str) -> None:
    """CEM_AUTH=none may not listen beyond loopback even when tokens exist; an unknown mode
    is refused with its name."""
    make_token(tmp_path, "erin")
    out = subprocess.run(
        [sys.executable, "-m", "cem_service", "serve", "--host", "0.0.0.0", "--port", "1",
         "--data-dir", str(tmp_path)],
        capture_output=True, text=True, timeout=60, env={**os.environ, "CEM_AUTH": auth},
    )  # fmt: skip
    assert out.returncode == 2 and message in out.stderr, out.stderr
