"""A real Dask cluster on 127.0.0.1 for the service tests: one ``dask scheduler`` and
``dask worker`` processes (each a nanny with one single-threaded worker), started from this
virtual environment's ``dask`` command with a scheduler file. Every process runs in its own
session and is killed with its process group at ``stop``; every wait is bounded."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

DASK = Path(sys.executable).with_name("dask")
START_TIMEOUT = 120.0  # [s] a loaded 2-core machine takes a few seconds per process


class DaskCluster:
    def __init__(self, root: Path) -> None:
        self.root = root
        self.scheduler_file = root / "scheduler.json"
        self.procs: list[subprocess.Popen[bytes]] = []

    def _spawn(self, name: str, *args: str) -> subprocess.Popen[bytes]:
        self.root.mkdir(parents=True, exist_ok=True)
        with open(self.root / f"{name}.log", "ab") as log:
            proc = subprocess.Popen(
                [str(DASK), *args],
                stdout=log,
                stderr=log,
                stdin=subprocess.DEVNULL,
                start_new_session=True,
                cwd=self.root,
            )
        self.procs.append(proc)
        return proc

    def start(self, workers: int) -> DaskCluster:
        self._spawn(
            "scheduler",
            "scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            "0",
            "--no-dashboard",
            "--scheduler-file",
            str(self.scheduler_file),
        )
        self._wait(lambda: self.scheduler_file.exists() and self.address, "the scheduler file")
        for _ in range(workers):
            self.add_worker()
        return self

    @property
    def address(self) -> str:
        try:
            return str(json.loads(self.scheduler_file.read_text())["address"])
        except (OSError, ValueError, KeyError):
            return ""

    def add_worker(self) -> None:
        n = sum(1 for p in self.root.glob("worker-*.log"))
        self._spawn(
            f"worker-{n}",
            "worker",
            "--scheduler-file",
            str(self.scheduler_file),
            "--host",
            "127.0.0.1",
            "--nworkers",
            "1",
            "--nthreads",
            "1",
            "--no-dashboard",
            "--death-timeout",
            "60",
            "--local-directory",
            str(self.root / f"worker-{n}"),
        )

    def _wait(self, ready, what: str) -> None:
        deadline = time.monotonic() + START_TIMEOUT
        while time.monotonic() < deadline:
            if ready():
                return
            dead = [p for p in self.procs if p.poll() is not None]
            if dead:
                raise RuntimeError(f"a Dask process exited {dead[0].returncode}:\n{self.tail()}")
            time.sleep(0.1)
        raise TimeoutError(f"no {what} after {START_TIMEOUT} s:\n{self.tail()}")

    def tail(self, n: int = 30) -> str:
        out = []
        for log in sorted(self.root.glob("*.log")):
            lines = log.read_text(errors="replace").splitlines()[-n:]
            out.append(f"--- {log.name}\n" + "\n".join(lines))
        return "\n".join(out)

    def stop(self) -> None:
        """Workers first (each with its nanny, worker process and job subprocesses), then
        the scheduler: SIGTERM to the process group, SIGKILL after 10 s."""
        for proc in reversed(self.procs):
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(10)
            with contextlib.suppress(ProcessLookupError):  # a dead worker's job subprocess
                os.killpg(proc.pid, signal.SIGKILL)
