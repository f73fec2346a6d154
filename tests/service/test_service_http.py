"""HTTP hygiene on real servers: the Host allow-list of a server without authentication (DNS
rebinding), the CORS policy, problem+json for every error (unknown routes, 405, Range) and
failure messages without server paths."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from cem_core import example_case
from cem_service.api.views import public_message
from svc_harness import Server, submit, wait_status

PROBLEM = "application/problem+json"


def problem(r: httpx.Response, status: int) -> dict[str, Any]:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith(PROBLEM), r.headers
    doc = r.json()
    assert doc["status"] == status and doc["type"] and doc["title"]
    return doc


def make_token(data_dir: Path, owner: str) -> str:
    out = subprocess.run(
        [sys.executable, "-m", "cem_service", "token", "create", "--owner", owner,
         "--data-dir", str(data_dir)],
        check=True, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    return out.stdout.strip()


@pytest.fixture(scope="module")
def open_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    """No token (CEM_AUTH=none), two extra host names, no job slots."""
    s = Server(
        tmp_path_factory.mktemp("http-open"),
        env={"CEM_WORKERS": "0", "CEM_ALLOWED_HOSTS": "cem.test, proxy.example."},
    ).start()
    yield s
    s.stop()


@pytest.mark.parametrize(
    "host",
    [
        "evil.example",
        "evil.example:8000",
        "127.0.0.1.evil.example",
        "localhost.evil.example",
        "10.0.0.1",
        "[::ffff:10.0.0.1]",
        "cem.test.evil.example",
        "localhost:notaport",
    ],
)
def test_a_foreign_host_is_refused_without_tokens(open_server: Server, host: str) -> None:
    with open_server.client() as c:
        doc = problem(c.get("/jobs", headers={"Host": host}), 421)
        assert doc["errors"][0]["field"] == "Host" and "CEM_ALLOWED_HOSTS" in doc["detail"]
        problem(submit(c, example_case("rebound"), Host=host), 421)
        assert c.get("/jobs").json()["jobs"] == []  # nothing was submitted


@pytest.mark.parametrize(
    "host",
    [
        "localhost",
        "LOCALHOST:8000",
        "127.0.0.1",
        "127.0.0.2:1",
        "[::1]",
        "[::1]:8000",
        "app.localhost",
        "cem.test",
        "CEM.TEST:99",
        "proxy.example",
        "proxy.example.",
    ],
)
def test_loopback_and_configured_hosts_are_served(open_server: Server, host: str) -> None:
    with open_server.client() as c:
        assert c.get("/jobs", headers={"Host": host}).status_code == 200


def test_with_tokens_the_host_is_not_checked(tmp_path: Path) -> None:
    """A rebound page has no bearer token: with tokens, authentication is the guard."""
    token = make_token(tmp_path, "ann")
    server = Server(tmp_path, env={"CEM_WORKERS": "0"}).start()
    try:
        with server.client(token) as ann, server.client() as anon:
            assert ann.get("/jobs", headers={"Host": "evil.example"}).status_code == 200
            problem(anon.get("/jobs", headers={"Host": "evil.example"}), 401)
    finally:
        server.stop()


def test_no_cross_origin_access_by_default(open_server: Server) -> None:
    origin = {"Origin": "http://evil.example"}
    with open_server.client() as c:
        r = c.get("/jobs", headers=origin)
        assert r.status_code == 200 and "access-control-allow-origin" not in r.headers
        pre = c.options(
            "/processes/cem-simulation/execution",
            headers={**origin, "Access-Control-Request-Method": "POST"},
        )
        problem(pre, 405)
        assert "access-control-allow-origin" not in pre.headers


def test_configured_origins_get_cors(server_factory: Callable[..., Server]) -> None:
    app = "http://app.example"
    server = server_factory(env={"CEM_WORKERS": "0", "CEM_CORS_ORIGINS": f"{app},http://b.example"})
    with server.client() as c:
        r = submit(c, example_case("rebound"), Origin=app)
        assert r.status_code == 201
        assert r.headers["access-control-allow-origin"] == app
        exposed = r.headers["access-control-expose-headers"].lower()
        assert "location" in exposed and "etag" in exposed
        assert "access-control-allow-credentials" not in r.headers
        pre = c.options(
            "/processes/cem-simulation/execution",
            headers={
                "Origin": app,
                "Access-Control-Request-Method": "POST",
                "Access-Control-Request-Headers": "content-type, idempotency-key, prefer",
            },
        )
        assert pre.status_code == 200 and "POST" in pre.headers["access-control-allow-methods"]
        evil = {"Origin": "http://evil.example", "Access-Control-Request-Method": "POST"}
        refused = problem(c.options("/processes/cem-simulation/execution", headers=evil), 400)
        assert "origin" in refused["detail"].lower()
        other = c.get("/jobs", headers={"Origin": "http://evil.example"})
        assert "access-control-allow-origin" not in other.headers


def test_any_origin_without_authentication_is_refused(tmp_path: Path) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "cem_service", "serve", "--port", "1", "--data-dir",
         str(tmp_path)],
        capture_output=True, text=True, timeout=60, env={**os.environ, "CEM_CORS_ORIGINS": "*"},
    )  # fmt: skip
    assert out.returncode == 2 and "CEM_CORS_ORIGINS" in out.stderr, out.stderr


@pytest.mark.parametrize(
    ("env", "args", "line"),
    [
        ({"CEM_LIMIT_MEMORY_BYTES": "4G"}, [], "CEM_LIMIT_MEMORY_BYTES: expected a whole number"),
        ({"CEM_LEASE_S": "-3"}, [], "lease_s: expected a number greater than 0; got -3"),
        ({"CEM_LIMIT_WALL_S": "-1"}, [], "wall_s: expected a number of at least 0; got -1"),
        ({}, ["--workers", "-1"], "workers: expected a number of at least 0; got -1"),
    ],
)
def test_a_setting_out_of_its_range_is_one_line_and_exit_2(
    tmp_path: Path, env: dict[str, str], args: list[str], line: str
) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "cem_service", "serve", "--port", "1", "--data-dir",
         str(tmp_path), *args],
        capture_output=True, text=True, timeout=60, env={**os.environ, **env},
    )  # fmt: skip
    assert out.returncode == 2, out.stderr
    lines = out.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {line}"), out.stderr


def test_routing_errors_are_problem_json(open_server: Server) -> None:
    with open_server.client() as c:
        problem(c.get("/no/such/route"), 404)
        doc = problem(c.put("/jobs"), 405)
        assert doc["title"] == "Method not allowed"
        assert c.put("/jobs").headers["allow"] == "GET"
        assert c.post("/jobs/x").headers["allow"] == "DELETE, GET"
        problem(
            c.post(
                "/processes/cem-simulation/execution",
                content=b"{not json",
                headers={"content-type": "application/json"},
            ),
            422,
        )
        problem(
            c.post(
                "/processes/cem-simulation/execution",
                content=b"{}",
                headers={"content-type": "text/plain"},
            ),
            422,
        )


def test_range_errors_are_problem_json(server_factory: Callable[..., Server]) -> None:
    server = server_factory(env={"CEM_WORKERS": "1"})
    with server.client() as c:
        job_id = submit(c, example_case("rebound")).json()["jobID"]
        wait_status(c, job_id, ("successful",), timeout=600)
        href = f"/jobs/{job_id}/results/trajectory"
        size = int(c.head(href).headers["content-length"])
        part = c.get(href, headers={"Range": "bytes=0-99"})
        assert part.status_code == 206 and len(part.content) == 100
        for bad in ("bytes=abc", "bytes=20-10", "items=0-5", "bytes"):
            doc = problem(c.get(href, headers={"Range": bad}), 400)
            assert "range" in doc["detail"].lower(), doc
        doc = problem(c.get(href, headers={"Range": f"bytes={size + 10}-"}), 416)
        assert (
            c.get(href, headers={"Range": f"bytes={size + 10}-"}).headers["content-range"]
            == f"bytes */{size}"
        )


@pytest.fixture
def short_dir() -> Iterator[Path]:
    """A data directory with a short path: the worker keeps 200 characters of an error, and
    the file's whole path must fit for its name to be shown relative to the job."""
    path = Path(tempfile.mkdtemp(prefix="cem", dir="/tmp"))
    yield path / "data"
    shutil.rmtree(path, ignore_errors=True)


def test_failure_messages_name_no_server_path(
    short_dir: Path, server_factory: Callable[..., Server]
) -> None:
    """A job that hits the output-size limit fails with the file's error; its message names
    the file relative to the job, never the data directory."""
    # at 3000 bytes HDF5 fails writing the file's first blocks, naming the file by its path
    server = server_factory(
        env={"CEM_WORKERS": "1", "CEM_LIMIT_OUTPUT_BYTES": "3000"}, data_dir=short_dir
    )
    case = example_case("rebound")
    case["output"] = {"every": 1}
    case["duration"] = 0.05
    with server.client() as c:
        job_id = submit(c, case).json()["jobID"]
        info = wait_status(c, job_id, ("failed",), timeout=600)
        assert info["failure"] == "output_size_limit", info
        doc = problem(c.get(f"/jobs/{job_id}/results"), 422)
    data = str(server.data_dir.resolve())
    for text in (info["message"], doc["detail"]):
        assert data not in text and str(server.data_dir) not in text, text
        assert "/work/" not in text and "/results/" not in text, text
    from cem_service.db import Database
    from cem_service.store import JobStore

    stored = JobStore(Database(server.data_dir / "jobs.sqlite3")).get(job_id, owner=None)
    assert stored is not None
    if f"{job_id}.1/out/trajectory.h5" in stored.message:  # the worker names the file's path
        assert "'out/trajectory.h5'" in info["message"], info["message"]
        assert "'out/trajectory.h5'" in doc["detail"], doc
    else:  # or the worker already leaves the path out
        assert "/work/" not in stored.message, stored.message


class _Job:
    id = "5f2c-aa"

    def __init__(self, message: str) -> None:
        self.message = message


@pytest.mark.parametrize(
    ("message", "public"),
    [
        (
            "OSError: File too large: '/srv/cem data/work/5f2c-aa.2/out/trajectory.h5'",
            "OSError: File too large: 'out/trajectory.h5'",
        ),
        (
            'No space left: b"/srv/d/results/5f2c-aa/3/summary.json"',
            'No space left: b"summary.json"',
        ),
        ("at /srv/d/work/5f2c-aa.1/out/events.json now", "at out/events.json now"),
        (
            'File "/usr/lib/python3.11/site-packages/h5py/_hl/files.py", line 3',
            'File "files.py", line 3',
        ),
        ("kn = 1e5 dyn/cm^2 at 1 cm/s, 1/2 of dt", "kn = 1e5 dyn/cm^2 at 1 cm/s, 1/2 of dt"),
    ],
)
def test_public_message(message: str, public: str) -> None:
    assert public_message(_Job(message)) == public  # type: ignore[arg-type]
