"""Warm workers without a server: the compile lock between processes (cem_core.compile_lock),
a spare that never compiles and stops warming when its job arrives, the local executor's
spares (one per worker even while every worker is busy) and its fork server."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

from cem_service.executors import LocalExecutor
from cem_service.forkserver import Child
from cem_service.settings import Limits, Settings
from svc_harness import NUMBA_CACHE, chain_case, prime_numba_cache, wait_for

TOY = """
from cem_core.jit import kernel

@kernel
def toy(x: float) -> float:
    s = 0.0
    for i in range(100):
        s += x * i
    return s
"""

HOLDER = """
import sys, time, pathlib
from cem_core.compile_lock import hold
import toy
d = pathlib.Path(sys.argv[1])
with hold():
    (d / "held").touch()
    while not (d / "go").exists():
        time.sleep(0.05)
    toy.toy(1.0)
"""

WAITER = """
import sys, json, pathlib
from cem_core.compile_lock import load_or_compile, waiting_notice
from cem_core.compiling import compile_count
import toy
d = pathlib.Path(sys.argv[1])
def notice(seconds, holder):  # whole or not at all: the test reads it once it exists
    (d / "waiting.part").write_text(holder)
    (d / "waiting.part").replace(d / "waiting")
with waiting_notice(notice), compile_count() as count:
    value = load_or_compile(lambda: toy.toy(1.0))
print(json.dumps({"value": value, "compiled": count.kernels}))
"""


def _compile_log(cache_root: Path) -> list[str]:
    return [
        line
        for log in cache_root.glob("cem-*/compile.log")
        for line in log.read_text().splitlines()
    ]


def test_a_compile_in_progress_is_waited_for_then_loaded(tmp_path: Path) -> None:
    for name, text in (("toy.py", TOY), ("holder.py", HOLDER), ("waiter.py", WAITER)):
        (tmp_path / name).write_text(text)
    env = {**os.environ, "PYTHONPATH": str(tmp_path), "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    run = [sys.executable]
    holder = subprocess.Popen([*run, str(tmp_path / "holder.py"), str(tmp_path)], env=env)
    waiter = None
    try:
        wait_for(lambda: (tmp_path / "held").exists(), 120, what="the holder's lock")
        waiter = subprocess.Popen(
            [*run, str(tmp_path / "waiter.py"), str(tmp_path)], env=env, stdout=subprocess.PIPE
        )
        # the waiter needs the kernel that the holder is about to compile: it waits
        wait_for(lambda: (tmp_path / "waiting").exists(), 120, what="the waiter to wait")
        assert (tmp_path / "waiting").read_text() == str(holder.pid)
        (tmp_path / "go").touch()
        assert holder.wait(120) == 0
        out, _ = waiter.communicate(timeout=120)
    finally:  # reaped and closed even when a check failed, so no later test inherits them
        for proc in (holder, waiter):
            if proc is not None and proc.poll() is None:
                proc.kill()
            if proc is not None:
                proc.wait(30)
        if waiter is not None and waiter.stdout is not None:
            waiter.stdout.close()
    assert waiter.returncode == 0
    assert json.loads(out) == {"value": 4950.0, "compiled": 0}  # loaded what the holder saved
    lines = _compile_log(tmp_path / "cache")
    assert len(lines) == 1 and f"pid={holder.pid} " in lines[0] and "toy(float64)" in lines[0]


def _spare(env: dict[str, str]) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "cem_service.worker", "--warm"],
        stdin=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
        text=True,
    )


def _worker_env(cache: str) -> dict[str, str]:
    return {
        **os.environ,
        "NUMBA_CACHE_DIR": cache,
        "NUMBA_NUM_THREADS": "1",
        "CEM_PARENT_PID": str(os.getpid()),
    }


def _end(proc: subprocess.Popen[str]) -> None:
    if proc.poll() is None:
        proc.kill()
    proc.wait(30)
    for reader in threading.enumerate():
        if reader.name == f"spare-{proc.pid}":
            reader.join(30)  # it reads stderr to its end
    for pipe in (proc.stdin, proc.stderr):
        if pipe is not None:
            pipe.close()


def _spare_line(proc: subprocess.Popen[str], timeout: float = 180.0) -> str:
    """The spare's line about its warm-up, read from its stderr within ``timeout``."""
    assert proc.stderr is not None
    lines: list[str] = []
    reader = threading.Thread(
        target=lambda: lines.extend(iter(proc.stderr.readline, "")), name=f"spare-{proc.pid}"
    )
    reader.start()
    mine = f"spare {proc.pid}: "
    try:
        return str(
            wait_for(
                lambda: next((x.strip() for x in lines if x.startswith(mine)), None),
                timeout,
                what="the spare's warm-up line",
            )
        )
    finally:
        if proc.poll() is None and not any(x.startswith(mine) for x in lines):
            proc.kill()  # (then the reader ends)
        reader.join(0)


def test_a_spare_in_a_cold_cache_compiles_nothing(tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    proc = _spare(_worker_env(str(cache)))
    try:
        line = _spare_line(proc)
        assert proc.stdin is not None
        proc.stdin.close()  # no job: the spare retires
        assert proc.wait(60) == 0
    finally:
        _end(proc)
    assert line.endswith("0 step builds loaded from the cache, every cached example build")
    assert _compile_log(cache) == []


def _executor_settings(tmp_path: Path, **kw: Any) -> Settings:
    """Settings of an executor on one Numba thread and the primed cache, without the primer."""
    return Settings(
        data_dir=tmp_path / "data",
        numba_threads=1,
        numba_cache_dir=Path(NUMBA_CACHE),
        prime=False,
        **kw,
    )


def _spec(tmp_path: Path, case: dict[str, Any]) -> dict[str, Any]:
    return {
        "job_id": "j1",
        "attempt": 1,
        "case": case,
        "work_dir": str(tmp_path / "work"),
        "result_dir": str(tmp_path / "results" / "j1" / "1"),
        "limits": Limits().to_dict(),
    }


def test_a_spare_stops_warming_when_its_job_arrives(tmp_path: Path) -> None:
    from cem_core import example_case

    prime_numba_cache()  # the examples' builds are cached: a full warm-up would load them all
    spec = _spec(tmp_path, example_case("rebound"))
    proc = _spare(_worker_env(NUMBA_CACHE))
    try:
        assert proc.stdin is not None
        proc.stdin.write(json.dumps(spec) + "\n")  # while it still imports
        proc.stdin.close()
        line = _spare_line(proc)
        assert proc.wait(120) == 0
    finally:
        _end(proc)
    assert line.endswith("0 step builds loaded from the cache, then its job came")
    work = Path(spec["work_dir"])
    assert json.loads((work / "outcome.json").read_text())["status"] == "successful"
    # it loaded its own build, compiling nothing, then ran
    assert json.loads((work / "warming").read_text()) == {"phase": "loading", "kernels": 0}
    assert (work / "running").exists()


def test_the_executor_keeps_a_spare_for_a_busy_worker(tmp_path: Path) -> None:
    from cem_core import example_case

    prime_numba_cache()
    settings = _executor_settings(tmp_path, workers=1, fork_server=False)
    ex = LocalExecutor(settings)
    procs = []
    try:
        ex.maintain()
        assert len(ex.spares) == 1
        first = ex.spares[0]
        handle = ex.start(_spec(tmp_path, example_case("rebound")))
        assert handle.proc is first and ex.capacity() == 0
        ex.maintain()  # the worker is busy: its next job's spare warms meanwhile
        assert len(ex.spares) == 1 and ex.spares[0] is not first
        procs = [first, ex.spares[0]]
        outcome = wait_for(handle.poll, 120, what="the job")
        assert outcome["status"] == "successful"
    finally:
        ex.shutdown()
    assert procs and all(proc.poll() is not None for proc in procs)  # the spare retired


def test_the_fork_server_runs_each_job_in_a_child_and_reaps_it(tmp_path: Path) -> None:
    from cem_core import example_case

    prime_numba_cache()
    settings = _executor_settings(tmp_path, workers=2)
    ex = LocalExecutor(settings)
    try:
        assert ex.forks is not None
        server = ex.forks.proc.pid
        ok = ex.start({**_spec(tmp_path, example_case("rebound")), "work_dir": str(tmp_path / "a")})
        assert isinstance(ok.proc, Child) and ok.proc.pid != server
        long = chain_case(1000, 60.0)
        hung = ex.start({**_spec(tmp_path, long), "job_id": "j2", "work_dir": str(tmp_path / "b")})
        assert wait_for(ok.poll, 120, what="the first job")["status"] == "successful"
        assert (tmp_path / "a" / "pid").read_text() == str(ok.proc.pid)  # it ran the job
        wait_for(lambda: (tmp_path / "b" / "progress").exists(), 120, what="the second job")
        assert _parent(hung.proc.pid) == server
        hung.kill()
        outcome = wait_for(hung.poll, 30, what="the killed job")
        assert (outcome["status"], outcome.get("signal")) == ("crashed", "SIGKILL")
        assert not [pid for pid in _children(server) if _state(pid) == "Z"]
    finally:
        ex.shutdown()
    assert ex.forks is not None and ex.forks.proc.poll() is not None


def _stat(pid: int) -> list[str]:
    return Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()


def _parent(pid: int) -> int:
    return int(_stat(pid)[1])


def _state(pid: int) -> str:
    try:
        return _stat(pid)[0]
    except OSError:
        return "gone"


def _children(pid: int) -> list[int]:
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            if int(stat.read_text().rpartition(")")[2].split()[1]) == pid:
                found.append(int(stat.parent.name))
        except (OSError, ValueError):
            continue
    return found
