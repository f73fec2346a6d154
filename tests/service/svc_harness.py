"""A real ``cem serve`` (uvicorn) in a subprocess on 127.0.0.1, and bounded wait helpers.

A plain module (not ``conftest``) so that tests and ``benchmarks/service.py`` can import it
by a name no other test directory uses."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import h5py
import httpx
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
NUMBA_CACHE = os.environ.get("NUMBA_CACHE_DIR", str(ROOT / ".numba-cache"))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


_PRIMED = False


def prime_numba_cache() -> None:
    """Compile (or load) every kernel into the shared cache once per test session, so that
    no job compiles inside a test's timeouts. Takes seconds when the cache is warm."""
    global _PRIMED
    if _PRIMED:
        return
    env = {
        **os.environ,
        "NUMBA_CACHE_DIR": NUMBA_CACHE,
        "NUMBA_NUM_THREADS": "1",
        "OMP_NUM_THREADS": "1",
    }
    Path(NUMBA_CACHE).mkdir(parents=True, exist_ok=True)
    # the servers below run 1 Numba thread per worker, so their own primer finds it done
    subprocess.run(
        [sys.executable, "-m", "cem_service.primer", "1"],
        env=env,
        check=True,
        timeout=1200,
        stdin=subprocess.DEVNULL,
    )
    _PRIMED = True


class Server:
    """``python -m cem_service serve`` with ``CEM_*`` settings; restartable on the same data."""

    def __init__(
        self, data_dir: Path, env: dict[str, str] | None = None, args: list[str] | None = None
    ) -> None:
        self.data_dir = data_dir
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.env = {
            **os.environ,
            "NUMBA_CACHE_DIR": NUMBA_CACHE,
            "CEM_POLL_S": "0.05",
            "CEM_NUMBA_CACHE_DIR": NUMBA_CACHE,
            "CEM_NUMBA_THREADS": "1",
            "CEM_LEASE_S": "4",
            "CEM_STOP_GRACE_S": "1",
            **(env or {}),
        }
        self.args = args or []
        self.proc: subprocess.Popen[bytes] | None = None
        self.log = data_dir / "server.log"

    def start(self, timeout: float = 60.0) -> Server:
        prime_numba_cache()
        self.data_dir.mkdir(parents=True, exist_ok=True)
        cmd = [
            sys.executable,
            "-m",
            "cem_service",
            "serve",
            "--port",
            str(self.port),
            "--data-dir",
            str(self.data_dir),
            "--log-level",
            "warning",
            *self.args,
        ]
        with open(self.log, "ab") as log:
            self.proc = subprocess.Popen(
                cmd, env=self.env, stdout=log, stderr=log, cwd=self.data_dir
            )
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited {self.proc.returncode}:\n{self.tail()}")
            try:
                if httpx.get(self.url + "/ready", timeout=1).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        raise TimeoutError(f"server not ready after {timeout} s:\n{self.tail()}")

    def tail(self, n: int = 60) -> str:
        try:
            return "\n".join(self.log.read_text(errors="replace").splitlines()[-n:])
        except OSError:
            return ""

    def client(self, token: str | None = None) -> httpx.Client:
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        return httpx.Client(base_url=self.url, headers=headers, timeout=30)

    def kill(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGKILL)
            self.proc.wait(10)

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                self.kill()


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` exists."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def wait_for(
    fn: Callable[[], Any], timeout: float = 60.0, interval: float = 0.1, what: str = "condition"
) -> Any:
    """Call ``fn`` until it returns something truthy; fail after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = fn()
        if value:
            return value
        time.sleep(interval)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def wait_status(
    client: httpx.Client, job_id: str, statuses: tuple[str, ...], timeout: float = 90.0
) -> dict[str, Any]:
    def check() -> dict[str, Any] | None:
        info = client.get(f"/jobs/{job_id}").json()
        return info if info["status"] in statuses else None

    return wait_for(check, timeout, what=f"job {job_id} in {statuses}")


def submit(client: httpx.Client, case: dict[str, Any], **headers: str) -> httpx.Response:
    return client.post(
        "/processes/cem-simulation/execution", json={"inputs": {"case": case}}, headers=headers
    )


def direct_run(case: dict[str, Any], out: Path) -> None:
    """``cem_core.run`` of ``case`` in a fresh process with a worker's environment."""
    code = (
        "import json,sys;from cem_core import run,load_case;"
        "run(load_case(json.load(sys.stdin)),sys.argv[1])"
    )
    env = {
        **os.environ,
        "NUMBA_NUM_THREADS": "1",
        "OMP_NUM_THREADS": "1",
        "NUMBA_CACHE_DIR": NUMBA_CACHE,
    }
    subprocess.run(
        [sys.executable, "-c", code, str(out)],
        input=json.dumps(case).encode(),
        env=env,
        check=True,
        timeout=120,
    )


def download(client: httpx.Client, job_id: str) -> dict[str, bytes]:
    manifest = client.get(f"/jobs/{job_id}/results").json()
    files = {}
    for name, ref in manifest.items():
        body = client.get(ref["href"]).content
        assert len(body) == ref["size"] and hashlib.sha256(body).hexdigest() == ref["sha256"]
        files[name] = body
    return files


def datasets(path: Path) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    with h5py.File(path, "r") as f:

        def visit(name: str, obj: Any) -> None:
            if isinstance(obj, h5py.Dataset) and not name.startswith("parameters"):
                out[name] = obj[()]

        f.visititems(visit)
    return out


def attempts(server: Server, job_id: str) -> list[dict[str, Any]]:
    from cem_service.db import Database
    from cem_service.store import JobStore

    return JobStore(Database(server.data_dir / "jobs.sqlite3")).attempts(job_id)


def chain_case(n: int, duration: float, every: int = 100) -> dict[str, Any]:
    """``n`` bonded discs in a row, free in space: a compute-bound case (no wall)."""
    from cem_core import example_case

    case = example_case("rebound")
    case["contacts"].pop("element_wall", None)
    # overlapping neighbours: touching discs alone would exert no force and cost nothing
    case.update(
        elements={"generator": "chain", "n": n, "radius": 0.08, "overlap": 0.002},
        walls=[],
        duration=duration,
        output={"every": every},
    )
    return case
