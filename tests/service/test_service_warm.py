"""A fresh ``cem serve`` warms up without getting in a job's way, on real servers.

- On a cold cache, the first job compiles its own scene at once (the primer, which had
  started on the examples, is stopped), its status and ``/ready`` say ``warming`` with the
  count of kernels compiled, the compile does not count against the wall-clock limit, and
  across the processes no two compiles ran at once and no kernel was compiled twice.
- The primer runs only while no job runs, is reported by ``/ready`` while it warms, and is
  reaped when it ends (no zombie).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from cem_service.primer import primed_marker
from svc_harness import NUMBA_CACHE, Server, prime_numba_cache, submit, wait_for

READY_WAIT_S = 600.0  # the primer loading every example's build on a loaded machine
COLD_JOB_S = 1500.0  # one scene compiled cold on a loaded 2-core machine


class Sampler:
    """``/ready`` (and a job's status) every 50 ms in a thread, until stopped."""

    def __init__(self, server: Server) -> None:
        self.server = server
        self.job_id: str | None = None
        self.ready: list[dict[str, Any]] = []
        self.status: list[dict[str, Any]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> Sampler:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(30)

    def _run(self) -> None:
        with self.server.client() as c:
            while not self._stop.is_set():
                r = c.get("/ready")
                if r.status_code == 200:  # a 503 (a late supervisor tick) says nothing of warming
                    self.ready.append(r.json())
                if self.job_id is not None:
                    self.status.append(c.get(f"/jobs/{self.job_id}").json())
                time.sleep(0.05)

    def until(self, check: Callable[[], Any], timeout: float, what: str) -> Any:
        return wait_for(check, timeout, interval=0.05, what=what)


def _zombies(pid: int) -> list[int]:
    """The children of ``pid`` that ended and were not reaped."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rpartition(")")[2].split()
        except OSError:
            continue
        if fields[0] == "Z" and int(fields[1]) == pid:
            found.append(int(stat.parent.name))
    return found


def _rebound() -> dict[str, Any]:
    from cem_core import example_case

    return example_case("rebound")


def test_primer_runs_while_idle_reports_and_is_reaped(
    server_factory: Callable[..., Server], tmp_path: Path
) -> None:
    from cem_core.jit import kernel_cache_dir

    prime_numba_cache()
    # a warm cache without the primer's marker: the primer loads every build, then ends
    cache = tmp_path / "cache"
    warm = Path(kernel_cache_dir(NUMBA_CACHE))
    skip = shutil.ignore_patterns(".primed-*", "compile.log", "compile.lock")
    shutil.copytree(warm, cache / warm.name, ignore=skip)
    server = server_factory(env={"NUMBA_CACHE_DIR": str(cache), "CEM_NUMBA_CACHE_DIR": str(cache)})
    assert server.proc is not None
    with Sampler(server) as s:
        s.until(lambda: any("primer" in r.get("warming", {}) for r in s.ready), 60, "the primer")
        primer = next(r for r in s.ready if "primer" in r.get("warming", {}))
        assert primer["status"] == "warming"
        assert set(primer["warming"]["primer"]) == {"cases", "done", "kernels", "progress"}
        with server.client() as c:
            s.job_id = submit(c, _rebound()).json()["jobID"]
        s.until(lambda: s.status and s.status[-1]["status"] == "successful", 120, "the job")
        # it starts again once the workers are idle, and ends having loaded every build
        marker = primed_marker(cache / warm.name, 1)
        s.until(marker.exists, READY_WAIT_S, "the primer to finish")
        s.until(
            lambda: s.ready[-1]["status"] == "ready" and "warming" not in s.ready[-1],
            60,
            "the primer to be reaped",
        )
    # while the job ran, the primer did not
    assert any(r["running"] > 0 for r in s.ready)
    assert not [r for r in s.ready if r["running"] > 0 and "primer" in r.get("warming", {})]
    assert _zombies(server.proc.pid) == []


LOG = re.compile(r"start=(\S+) pid=(\d+) depth=(\d+) seconds=(\S+) (.*)$")


def test_first_job_on_a_cold_cache_compiles_once_warming(
    server_factory: Callable[..., Server], tmp_path: Path
) -> None:
    cache = tmp_path / "cache"
    wall_s = 5.0
    # the scene's own build, as users run it (not the suite's all-parts one)
    env = {"NUMBA_CACHE_DIR": str(cache), "CEM_LIMIT_WALL_S": str(wall_s), "CEM_BUILD": ""}
    server = server_factory(env=env, start=False)
    del server.env["CEM_NUMBA_CACHE_DIR"]  # the default: the cache that `cem run` uses
    server.start()
    with Sampler(server) as s, server.client() as c:
        s.job_id = submit(c, _rebound()).json()["jobID"]
        s.until(
            lambda: s.status and s.status[-1]["status"] in ("successful", "failed"),
            COLD_JOB_S,
            "the first job",
        )
    server.stop()  # and its primer, which would go on compiling the examples meanwhile
    final = s.status[-1]
    assert final["status"] == "successful", final

    # the status said so while the kernels compiled, with a growing count
    counts = set()
    for info in s.status:
        m = re.fullmatch(
            r"warming: compiling the kernels of this scene \((\d+) kernels? compiled\)",
            info.get("message", ""),
        )
        if m:
            assert info["status"] == "running"
            counts.add(int(m[1]))
    assert len(counts) >= 2, [i.get("message") for i in s.status]
    assert any(r["status"] == "warming" and r["warming"].get("jobs") == 1 for r in s.ready)

    lines = [
        LOG.match(line)
        for log in cache.glob("cem-*/compile.log")
        for line in log.read_text().splitlines()
    ]
    assert lines and all(lines)
    entries = [(float(m[1]), int(m[2]), int(m[3]), float(m[4]), m[5]) for m in lines if m]
    kernels = [e[4] for e in entries]
    assert len(kernels) == len(set(kernels)), "a kernel was compiled twice"
    # the job's worker compiled the scene's step; that took longer than the wall-clock limit
    (job_pid,) = {e[1] for e in entries if e[4].startswith("advance__")}
    assert sum(e[3] for e in entries if e[1] == job_pid and e[2] == 0) > wall_s
    # `cem run` of the same scene loads what the server compiled: the cache is shared
    cli = subprocess.run(
        [
            str(Path(sys.executable).with_name("cem")),
            "run",
            "rebound",
            "-o",
            str(tmp_path / "r.h5"),
        ],
        env={**os.environ, **env},
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert cli.returncode == 0, cli.stderr
    assert "compiling the kernels" not in cli.stderr
    # one compile at a time: the outermost compiles of different processes never overlap
    tops = [(e[0], e[0] + e[3], e[1]) for e in entries if e[2] == 0]
    for a_start, a_end, a_pid in tops:
        for b_start, b_end, b_pid in tops:
            if a_pid != b_pid:
                assert a_end <= b_start + 1e-3 or b_end <= a_start + 1e-3, (a_pid, b_pid)
