"""The studies as OGC processes (issue 30, item 3), against a real ``cem serve`` on
127.0.0.1: ``cem-sweep`` and ``cem-converge`` own their member jobs.

- a sweep's members are ordinary jobs linked to it; its progress counts ended members;
  its table (JSON and CSV) holds what the local ``cem sweep`` writes for the same grid,
  with a failed member reported with its cause; the overlay and each member's files;
- a converge study's report is the local ``cem converge`` report, rung for rung;
- bad input is a 422 naming the field before anything is committed, and a study larger
  than the quota (members, or the sum of their costs) says how large;
- dismissing a study dismisses its members, a running one stopped;
- a study survives a SIGKILL of its server: the restarted server finishes it.

Members are tiny (two bonded discs pressed by a wall, the rebound): seconds each.
"""

from __future__ import annotations

import csv
import io
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx
import pytest
from tests.unit.test_cli import STACK  # two bonded discs pressed by a wall: a P-H probe

from svc_harness import Server, attempts, chain_case, pid_alive, wait_for, wait_status

JOB_TIMEOUT = 240.0  # [s] four tiny members on a loaded 2-core machine
PNG = b"\x89PNG\r\n\x1a\n"
GRIDS = {
    "contacts.element_element.cohesion": [0, 1e5],
    "dt": [2.5e-5, 1e-3],  # 1e-3 s is above critical_dt: refused when the member starts
}
VARYING = ("cpu_s", "wall_s", "file")  # a run's own timing, and where its file lies


def sweep(client: httpx.Client, inputs: dict[str, Any], **headers: str) -> httpx.Response:
    return client.post("/processes/cem-sweep/execution", json={"inputs": inputs}, headers=headers)


def converge(client: httpx.Client, inputs: dict[str, Any]) -> httpx.Response:
    return client.post("/processes/cem-converge/execution", json={"inputs": inputs})


def members(client: httpx.Client, job_id: str) -> list[dict[str, Any]]:
    r = client.get(f"/jobs/{job_id}/members")
    assert r.status_code == 200, r.text
    return list(r.json()["members"])


def local_sweep(tmp: Path) -> dict[str, Any]:
    from cem_core.sweep import Grid, expand, run_sweep
    from cem_service.study_plans import set_text

    grids = [Grid(f, [set_text(v) for v in values]) for f, values in GRIDS.items()]
    return run_sweep(expand(STACK, grids), tmp / "local", jobs=1)


def test_sweep_owns_its_members_and_its_table_is_the_local_one(
    server_factory: Callable[..., Server], tmp_path: Path
) -> None:
    server = server_factory(env={"CEM_WORKERS": "2"})
    with server.client() as c:
        r = sweep(c, {"case": STACK, "grids": GRIDS}, **{"Idempotency-Key": "sweep-1"})
        assert r.status_code == 201, r.text
        info = r.json()
        job_id = info["jobID"]
        assert info["processID"] == "cem-sweep" and info["members"] == 4
        assert r.headers["Location"].endswith(f"/jobs/{job_id}")
        again = sweep(c, {"case": STACK, "grids": GRIDS}, **{"Idempotency-Key": "sweep-1"})
        assert again.json()["jobID"] == job_id and again.headers["Idempotent-Replayed"] == "true"

        listed = members(c, job_id)
        assert [m["member"] for m in listed] == [0, 1, 2, 3]
        assert {m["parentID"] for m in listed} == {job_id}
        assert all(m["processID"] == "cem-simulation" for m in listed)
        # the list shows the study, its members only under it
        shown = [j["jobID"] for j in c.get("/jobs", params={"limit": 100}).json()["jobs"]]
        assert shown == [job_id]

        seen: list[int] = []

        def done() -> dict[str, Any] | None:
            now = c.get(f"/jobs/{job_id}").json()
            seen.append(now["progress"])
            return now if now["status"] in ("successful", "failed") else None

        info = wait_for(done, JOB_TIMEOUT, 0.05, what="the sweep")
        assert info["status"] == "successful", info
        assert info["progress"] == 100 and "2 complete" in info["message"]
        assert seen == sorted(seen), seen  # progress counts ended members: it never goes back
        statuses = sorted(m["status"] for m in members(c, job_id))
        assert statuses == ["failed", "failed", "successful", "successful"]

        results = c.get(f"/jobs/{job_id}/results").json()
        assert set(results) == {"table", "overlay", "members"}
        table = c.get(results["table"]["href"]).json()
        as_csv = c.get(results["table"]["href"], params={"f": "csv"}).text
        overlay = c.get(results["overlay"]["href"]).content
        member_doc = c.get(results["members"]["href"]).json()

    local = local_sweep(tmp_path)
    assert [k for k in table if k != "jobs"] == [k for k in local if k != "jobs"]
    assert table["grids"] == local["grids"] and table["case"] == local["case"]
    rows, ref = table["members"], local["members"]
    assert [list(r) for r in rows] == [list(r) for r in ref]  # the same columns, in order
    for row, expected in zip(rows, ref, strict=True):
        assert {k: v for k, v in row.items() if k not in VARYING} == {
            k: v for k, v in expected.items() if k not in VARYING
        }
    for row in rows:
        if row["status"] == "complete":
            assert row["cpu_s"] > 0.0 and row["file"].endswith("/results/trajectory")
        else:
            assert row["status"] == "invalid" and "above the stable limit" in row["cause"]
            assert row["file"] is None
    parsed = list(csv.DictReader(io.StringIO(as_csv)))
    assert [r["status"] for r in parsed] == [r["status"] for r in rows]
    assert [float(r["peak_load"] or "nan") for r in parsed if r["peak_load"]] == [
        r["peak_load"] for r in rows if r["peak_load"] is not None
    ]
    assert overlay.startswith(PNG) and table["overlay"] == "overlay.png"
    by_member = {m["member"]: m for m in member_doc}
    with server.client() as c:
        for row in rows:
            m = by_member[row["member"]]
            assert m["attempts"] and m["attempts"][-1]["outcome"] in ("successful", "failed")
            if row["file"]:
                body = c.get(row["file"])
                assert body.status_code == 200 and body.content.startswith(b"\x89HDF")
            else:
                assert m["failure"] == "invalid_case" and "above the stable limit" in m["message"]


def test_converge_report_is_the_local_one(
    server_factory: Callable[..., Server], tmp_path: Path
) -> None:
    from cem_core.converge import run_converge

    server = server_factory(env={"CEM_WORKERS": "2"})
    inputs = {"case": STACK, "quantities": ["peak_load", "element[0].y"], "rungs": 3, "tol": "1%"}
    with server.client() as c:
        r = converge(c, inputs)
        assert r.status_code == 201, r.text
        job_id = r.json()["jobID"]
        assert r.json()["members"] == 3
        info = wait_status(c, job_id, ("successful", "failed"), timeout=JOB_TIMEOUT)
        assert info["status"] == "successful", info
        results = c.get(f"/jobs/{job_id}/results").json()
        assert set(results) == {"report", "plot", "members"}
        report = c.get(results["report"]["href"]).json()
        assert c.get(results["plot"]["href"]).content.startswith(PNG)
    local = run_converge(STACK, inputs["quantities"], tmp_path, tol=0.01, rungs=3, jobs=1)
    assert report["case"] == local["case"] and report["tol"] == local["tol"]
    (lad,), (ref,) = report["ladders"], local["ladders"]
    assert [r["dt"] for r in lad["rows"]] == [r["dt"] for r in ref["rows"]]
    assert [r["values"] for r in lad["rows"]] == [r["values"] for r in ref["rows"]]
    assert [r["status"] for r in lad["rows"]] == [r["status"] for r in ref["rows"]]
    assert lad["analysis"] == ref["analysis"]
    for name, verdict in report["quantities"].items():
        expected = local["quantities"][name]
        for key in ("converged", "reason", "order", "orders", "estimate", "band", "used"):
            assert verdict[key] == expected[key], (name, key)
    assert all(r["file"].endswith("/results/trajectory") for r in lad["rows"])


@pytest.mark.parametrize(
    ("process", "inputs", "field", "words"),
    [
        (
            "cem-sweep",
            {"grids": {"contacts.element_element.cohesionn": [1, 2]}},
            "inputs.grids.contacts.element_element.cohesionn",
            "xtra",
        ),
        (
            "cem-sweep",
            {"grids": {"contacts.element_element.cohesion": [1e4, "lots"]}},
            "inputs.grids.contacts.element_element.cohesion",
            "number",
        ),
        (
            "cem-sweep",
            {"grids": {"nosuch.deep.field": [1, 2]}},
            "inputs.grids.nosuch.deep.field",
            "no such field",
        ),
        ("cem-sweep", {"grids": {"dt": []}}, "inputs.grids.dt", "empty"),
        ("cem-sweep", {"grids": {}}, "inputs.grids", "at least one grid"),
        (
            "cem-sweep",
            {"grids": {"elements": [{"from": "/etc/passwd"}]}},
            "inputs.grids.elements",
            "cannot read files",
        ),
        ("cem-sweep", {"grids": {"dt": "1e-5"}}, "inputs.grids.dt", "list"),
        ("cem-converge", {"quantities": ["nosuch_thing"]}, "inputs.quantities", "nosuch_thing"),
        ("cem-converge", {"quantities": ["restitution"]}, "inputs.quantities", "restitution"),
        ("cem-converge", {"quantities": []}, "inputs.quantities", "at least one"),
        ("cem-converge", {"quantities": ["peak_load"], "tol": "150%"}, "inputs.tol", "percentage"),
        ("cem-converge", {"quantities": ["peak_load"], "rungs": 2}, "inputs.rungs", "3 to 10"),
    ],
)
def test_bad_study_input_is_a_422_naming_the_field(
    process: str, inputs: dict[str, Any], field: str, words: str, study_server: Server
) -> None:
    with study_server.client() as c:
        r = c.post(f"/processes/{process}/execution", json={"inputs": {"case": STACK, **inputs}})
        assert r.status_code == 422, r.text
        assert r.headers["content-type"].startswith("application/problem+json")
        problem = r.json()
        fields = [e["field"] for e in problem["errors"]]
        assert field in fields, problem
        assert words in json.dumps(problem), problem
        assert c.get("/jobs").json()["jobs"] == []  # nothing committed


@pytest.fixture(scope="module")
def study_server(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """One server (running nothing) for the refusals: each is answered before any commit."""
    s = Server(
        tmp_path_factory.mktemp("refusals"),
        env={"CEM_WORKERS": "0", "CEM_MAX_STUDY_MEMBERS": "6", "CEM_PRIME": "false"},
    )
    s.start()
    yield s
    s.stop()


def test_a_study_over_the_quota_says_how_large(study_server: Server) -> None:
    from cem_core import estimate_cost, load_case

    one = estimate_cost(load_case(STACK))["element_steps"]
    with study_server.client() as c:
        grids = {"contacts.element_element.cohesion": [1, 2, 3], "dt": [1e-5, 2e-5, 2.5e-5]}
        r = sweep(c, {"case": STACK, "grids": grids})
        assert r.status_code == 422, r.text
        p = r.json()
        assert (p["limit"], p["allowed"], p["requested"]) == ("max_study_members", 6, 9)
        assert "9 members (3 x 3)" in p["detail"]
        assert c.get("/jobs").json()["jobs"] == []
    # the sum of the members' costs: each fits the quota, the five together do not
    env = {"CEM_WORKERS": "0", "CEM_MAX_ELEMENT_STEPS": str(int(4.5 * one)), "CEM_PRIME": "false"}
    server = Server(study_server.data_dir.parent / "sum", env=env).start()
    try:
        with server.client() as c:
            grid = {"contacts.element_element.cohesion": [1, 2, 3, 4, 5]}
            r = sweep(c, {"case": STACK, "grids": grid})
            assert r.status_code == 422, r.text
            p = r.json()
            assert p["limit"] == "max_element_steps" and p["requested"] == 5 * one
            assert "5 members" in p["detail"]
            ok = sweep(c, {"case": STACK, "grids": {"contacts.element_element.cohesion": [1, 2]}})
            assert ok.status_code == 201, ok.text
    finally:
        server.stop()


def test_dismissing_a_study_dismisses_its_members(
    server_factory: Callable[..., Server],
) -> None:
    server = server_factory(env={"CEM_WORKERS": "1"})
    long = chain_case(40, 50.0)  # minutes: it cannot end by itself
    with server.client() as c:
        r = sweep(c, {"case": long, "grids": {"contacts.element_element.kn": [1e7, 2e7, 4e7]}})
        assert r.status_code == 201, r.text
        job_id = r.json()["jobID"]
        first = members(c, job_id)[0]["jobID"]
        pid_file = server.data_dir / "work" / f"{first}.1" / "pid"
        wait_for(pid_file.exists, 120, what="member 0 to start")
        wait_for(
            lambda: c.get(f"/jobs/{job_id}").json()["status"] == "running",
            30,
            what="the study to run",
        )
        pid = int(pid_file.read_text())
        assert c.delete(f"/jobs/{job_id}").json()["status"] == "dismissed"
        listed = members(c, job_id)
        assert [m["status"] for m in listed] == ["dismissed"] * 3
        wait_for(lambda: not pid_alive(pid), 60, what="the running member's worker to stop")
        assert c.get(f"/jobs/{job_id}").json()["status"] == "dismissed"
        # a second dismiss removes the study and its members
        assert c.delete(f"/jobs/{job_id}").status_code == 200
        assert c.get(f"/jobs/{job_id}").status_code == 404
        assert c.get(f"/jobs/{first}").status_code == 404


def test_a_study_survives_a_server_crash(server_factory: Callable[..., Server]) -> None:
    first = server_factory(env={"CEM_WORKERS": "1"})
    case = chain_case(40, 0.4)  # a few seconds each
    grid = {"contacts.element_element.kn": [1e7, 2e7, 4e7]}
    with first.client() as c:
        job_id = sweep(c, {"case": case, "grids": grid}).json()["jobID"]
        wait_for(
            lambda: c.get(f"/jobs/{job_id}").json()["progress"] >= 33,
            JOB_TIMEOUT,
            what="one member ended",
        )
        ids = [m["jobID"] for m in members(c, job_id)]
    first.kill()
    time.sleep(0.5)
    second = server_factory(env={"CEM_WORKERS": "1"}, data_dir=first.data_dir)
    with second.client() as c:
        info = wait_status(c, job_id, ("successful", "failed"), timeout=JOB_TIMEOUT)
        assert info["status"] == "successful", info
        table = c.get(c.get(f"/jobs/{job_id}/results").json()["table"]["href"]).json()
        assert [r["status"] for r in table["members"]] == ["complete"] * 3
        for member in ids:
            runs = attempts(second, member)
            # a member interrupted by the crash ran again; none failed
            assert runs[-1]["outcome"] == "successful", runs
            assert all(a["outcome"] in ("successful", "interrupted") for a in runs), runs
