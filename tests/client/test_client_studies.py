"""The studies through the client (issue 30, item 3), against a real ``cem serve`` with a
bearer token on 127.0.0.1: ``CemClient.sweep`` / ``.converge`` (and the async twins) submit,
wait and return the table or report; the remote CLI ``cem sweep --url`` and
``cem converge --url`` print what the local commands print for the same input, save the
same files, and word a refused grid as the local command does (exit 2, ``field: message``).

Members are tiny (two bonded discs pressed by a wall): seconds each."""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("cem_service")
pytest.importorskip("uvicorn")

from cem_client import AsyncCemClient, CemClient
from real_service import harness, token_server
from tests.unit.test_cli import STACK  # two bonded discs pressed by a wall: a P-H probe

CEM = Path(sys.executable).with_name("cem")
TIMEOUT = 300.0  # [s] a few tiny members on a loaded 2-core machine
GRID = "contacts.element_element.cohesion=0,1e5"


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    yield from token_server(tmp_path_factory.mktemp("client-studies"))


def cli(*args: str, server: Any | None = None, cwd: Path | None = None) -> Any:
    env = dict(server.env if server is not None else harness().Server(Path(".")).env)
    if server is not None:
        env["CEM_TOKEN"] = server.token
    return subprocess.run(
        [str(CEM), *args],
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
        env=env,
        cwd=cwd,
        check=False,
    )


def test_sweep_and_converge_return_the_table_and_the_report(server: Any) -> None:
    with CemClient(server.url, token=server.token) as cem:
        done = cem.sweep(
            STACK,
            {"contacts.element_element.cohesion": [0, 1e5]},
            overrides=["duration=0.003"],
            timeout=TIMEOUT,
            progress=False,
        )
        assert done.job.status == "successful" and done.job.members == 2
        table = done.result
        assert table["base"] == ["duration=0.003"]
        assert [r["contacts.element_element.cohesion"] for r in table["members"]] == [0, 1e5]
        assert all(r["status"] == "complete" for r in table["members"])
        listed = cem.members(done.job.job_id)
        assert [m.member for m in listed] == [0, 1]
        assert {m.parent_id for m in listed} == {done.job.job_id}
        report = cem.converge(STACK, ["peak_load"], rungs=3, timeout=TIMEOUT, progress=False)
        assert report.job.members == 3
        (lad,) = report.result["ladders"]
        assert [r["status"] for r in lad["rows"]] == ["complete"] * 3
        assert "peak_load" in report.result["quantities"]

    async def twin() -> Any:
        async with AsyncCemClient(server.url, token=server.token) as cem:
            return await cem.sweep(STACK, {"dt": [2.5e-5]}, timeout=TIMEOUT, progress=False)

    done = asyncio.run(twin())
    assert [r["status"] for r in done.result["members"]] == ["complete"]


def _same(rows: list[dict[str, Any]], ref: list[dict[str, Any]]) -> None:
    """The same rows but for each run's own timing and where its file lies."""
    drop = ("cpu_s", "wall_s", "file")
    assert [{k: v for k, v in r.items() if k not in drop} for r in rows] == [
        {k: v for k, v in r.items() if k not in drop} for r in ref
    ]


def test_remote_cli_prints_the_local_table(server: Any, tmp_path: Path) -> None:
    from cem_core.study_commands import converge_lines, sweep_lines

    case = tmp_path / "stack.json"
    case.write_text(json.dumps(STACK))
    common = ["sweep", str(case), "--set-grid", GRID, "--set-grid", "dt=2.5e-5,1e-3", "-q"]
    local_dir, remote_dir = tmp_path / "local", tmp_path / "remote"
    local = cli(*common, "-o", str(local_dir), "--jobs", "1")
    assert local.returncode == 0, local.stderr
    remote = cli(*common, "-o", str(remote_dir), "--url", server.url, server=server)
    assert remote.returncode == 0, remote.stderr
    for name in ("sweep.json", "sweep.csv", "overlay.png"):
        assert (remote_dir / name).is_file(), name
    table = json.loads((remote_dir / "sweep.json").read_text())
    ref = json.loads((local_dir / "sweep.json").read_text())
    _same(table["members"], ref["members"])
    assert [r["status"] for r in table["members"]] == ["complete", "invalid"] * 2
    assert table["members"][0]["file"].startswith("/jobs/")  # ran on the server
    # printed by the local command's own function, from the same table
    assert remote.stdout.splitlines() == sweep_lines(table, remote_dir)
    assert len(remote.stdout.splitlines()) == len(local.stdout.splitlines())
    csv_head = (remote_dir / "sweep.csv").read_text().splitlines()[0]
    assert csv_head == (local_dir / "sweep.csv").read_text().splitlines()[0]

    conv = ["converge", str(case), "-Q", "peak_load", "--rungs", "3", "-q", "--json"]
    local = cli(*conv, "--jobs", "1")
    remote = cli(*conv, "--url", server.url, "-o", str(tmp_path / "c"), server=server)
    assert local.returncode == 0 and remote.returncode == 0, (local.stderr, remote.stderr)
    report, ref = json.loads(remote.stdout), json.loads(local.stdout)
    assert report == json.loads((tmp_path / "c" / "converge.json").read_text())
    (lad,), (ref_lad,) = report["ladders"], ref["ladders"]
    assert [r["values"] for r in lad["rows"]] == [r["values"] for r in ref_lad["rows"]]
    assert (
        report["quantities"]["peak_load"]["converged"]
        == (ref["quantities"]["peak_load"]["converged"])
    )
    text = cli(*conv[:-1], "--url", server.url, server=server)
    assert text.returncode == 0, text.stderr
    assert text.stdout.splitlines()[0] == "converge stack: peak_load; tol 1 %"
    assert len(text.stdout.splitlines()) == len(converge_lines(ref))


def test_remote_cli_refuses_a_bad_grid_as_the_local_one(server: Any, tmp_path: Path) -> None:
    out = tmp_path / "s"
    bad = "contacts.element_element.cohesion=1e4,lots"
    remote = cli(
        "sweep", "rebound", "--set-grid", bad, "-o", str(out), "--url", server.url, server=server
    )
    assert remote.returncode == 2, remote.stderr
    lines = [ln for ln in remote.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "number" in lines[0], lines
    assert lines[0].startswith("inputs.grids.contacts.element_element.cohesion:"), lines
    assert "Traceback" not in remote.stderr and not out.exists()
    # a grid that does not parse is refused here, before any request, in the same words
    empty = cli("sweep", "rebound", "--set-grid", "dt=", "-o", str(out), "--url", server.url)
    assert empty.returncode == 2 and empty.stderr.strip().startswith("dt: the grid is empty")
