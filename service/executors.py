"""Where attempts run. The supervisor only ever talks to an :class:`Executor`.

``LocalExecutor`` runs each attempt in a process of its own, never one the server forked
(nothing is inherited from the server's threads or Numba state): by default forked from
the fork server (:mod:`cem_service.forkserver`, an interpreter that imported everything
and runs no job), else (``fork_server`` off, or while the fork server is down) a fresh
interpreter, with ``workers`` warm spares that have already imported ``cem_core``, kept
also while every worker is busy so that the next job never waits for a spare's start-up.
It runs the background primer (:mod:`cem_service.primer`) while no job runs. The Dask
executor (:mod:`cem_service.dask_executor`) has the same interface.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from cem_service.forkserver import Child, ForkServer
from cem_service.primer import Primer
from cem_service.settings import Settings
from cem_service.worker import EXIT_DISK_FULL

__all__ = ["Executor", "Handle", "LocalExecutor", "read_outcome", "worker_env"]

MAX_FORK_RESTARTS = 3  # fork servers that may die in a row before jobs are spawned instead
log = logging.getLogger("cem_service.executors")


def worker_env(settings: Settings) -> dict[str, str]:
    """Environment of a worker: the Numba cache (by default the CLI's, cem_core.jit), thread
    count, priority, parent pid."""
    from cem_core.jit import CACHE_DIR
    from cem_service import __version__

    env = dict(os.environ)
    cache = settings.numba_cache_path(_core_version() + "+" + __version__)
    if cache is not None:
        cache.mkdir(parents=True, exist_ok=True)
    threads = str(settings.threads_per_worker)
    env.update(
        {
            "NUMBA_CACHE_DIR": CACHE_DIR if cache is None else str(cache.resolve()),
            "NUMBA_NUM_THREADS": threads,
            "OMP_NUM_THREADS": threads,
            "PYTHONUNBUFFERED": "1",
            "CEM_PARENT_PID": str(os.getpid()),
            "CEM_WORKER_NICE": str(settings.limits.nice),
        }
    )
    env.setdefault("NUMBA_THREADING_LAYER", "omp")
    return env


def _core_version() -> str:
    try:
        from importlib.metadata import version

        return version("cem")
    except Exception:
        return "dev"


def read_outcome(work_dir: Path, returncode: int | None) -> dict[str, Any]:
    """The worker's ``outcome.json``; else ``disk_full`` if the worker's exit code says so,
    or a ``crashed`` outcome naming the exit code or signal."""
    try:
        return dict(json.loads((work_dir / "outcome.json").read_text()))
    except (OSError, ValueError):
        pass
    if returncode is not None and returncode < 0:
        import signal

        try:
            name = signal.Signals(-returncode).name
        except ValueError:
            name = f"signal {-returncode}"
        return {
            "status": "crashed",
            "failure": "signal",
            "signal": name,
            "message": f"worker killed by {name}",
        }
    if returncode == EXIT_DISK_FULL:
        return {
            "status": "failed",
            "failure": "disk_full",
            "message": "disk_full: the disk of the data directory is full; the job's "
            "files were deleted",
        }
    return {
        "status": "crashed",
        "failure": "exit",
        "message": f"worker exited with code {returncode} and no outcome",
    }


class Handle(Protocol):
    job_id: str
    attempt: int
    work_dir: Path
    started: float  # time.monotonic()

    def poll(self) -> dict[str, Any] | None:
        """The outcome once the attempt has ended, else None."""

    def request_stop(self) -> None:
        """Ask the worker to stop between chunks."""

    def terminate(self) -> None: ...

    def kill(self) -> None: ...


class Executor(Protocol):
    def capacity(self) -> int:
        """How many more attempts can start right now."""

    def start(self, spec: dict[str, Any]) -> Handle: ...

    def maintain(self) -> None:
        """Periodic housekeeping (warm spares, the primer), called by the supervisor's loop."""

    def shutdown(self) -> None: ...


@dataclass
class LocalHandle:
    job_id: str
    attempt: int
    work_dir: Path
    proc: subprocess.Popen[bytes] | Child
    started: float = field(default_factory=time.monotonic)

    def poll(self) -> dict[str, Any] | None:
        rc = self.proc.poll()
        if rc is None:
            return None
        return read_outcome(self.work_dir, rc)

    def request_stop(self) -> None:
        (self.work_dir / "cancel").touch()

    def terminate(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()


def _wait_then(proc: subprocess.Popen[bytes] | Child, notify: Callable[[], None]) -> None:
    proc.wait()
    notify()


class LocalExecutor:
    """``workers`` concurrent subprocesses on this host, each running exactly one attempt."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.env = worker_env(settings)
        self.log_path = settings.data_dir / "logs" / "workers.log"
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        self.active: dict[tuple[str, int], LocalHandle] = {}
        self.spares: list[subprocess.Popen[bytes]] = []
        self._spawn_failures = 0
        self._next_spawn = 0.0
        self.primer = Primer(
            self.env, self.log_path, settings.data_dir / "logs" / "primer.json", settings.prime
        )
        self.notify: Callable[[], None] | None = None  # called when a worker exits
        forking = settings.fork_server and settings.workers > 0
        self.forks = ForkServer(self.env, self.log_path) if forking else None
        self._fork_restarts = 0  # fork servers that died since one last forked a job

    def _spawn(self, warm: bool) -> subprocess.Popen[bytes]:
        cmd = [sys.executable, "-m", "cem_service.worker", *(["--warm"] if warm else [])]
        with open(self.log_path, "ab") as log:
            return subprocess.Popen(
                cmd, stdin=subprocess.PIPE, stdout=log, stderr=log, env=self.env, close_fds=True
            )

    def capacity(self) -> int:
        self.active = {k: h for k, h in self.active.items() if h.proc.poll() is None}
        return max(0, self.settings.workers - len(self.active))

    def maintain(self) -> None:
        self.primer.maintain(busy=self.capacity() < self.settings.workers)
        if self.forks is not None and not self.forks.alive():
            self.forks.close()
            self._fork_restarts += 1
            if self._fork_restarts > MAX_FORK_RESTARTS:
                log.warning("the fork server keeps dying (see the workers' log): spawning")
                self.forks = None
            else:
                self.forks = ForkServer(self.env, self.log_path)
        alive = []
        for proc in self.spares:
            if proc.poll() is None:
                alive.append(proc)
            else:  # a spare died before it got a job (import error?): back off
                self._spawn_failures += 1
                self._next_spawn = time.monotonic() + min(30.0, 0.5 * 2**self._spawn_failures)
        self.spares = alive
        if self.forks is not None or not self.settings.warm_spares:
            return
        if time.monotonic() < self._next_spawn:
            return
        while len(self.spares) < self.settings.workers:  # one per worker, busy ones included
            self.spares.append(self._spawn(warm=True))

    def warming(self) -> dict[str, Any] | None:
        """The primer's progress while it runs (:meth:`Primer.progress`)."""
        return self.primer.progress()

    def start(self, spec: dict[str, Any]) -> LocalHandle:
        self.primer.stop()  # the job's own compile must not wait for the examples'
        proc = self._fork(spec)
        if proc is None:
            proc = self._spawn_for(spec)
        self._spawn_failures = 0
        if self.notify is not None:  # wake the supervisor the moment the worker exits
            threading.Thread(
                target=_wait_then,
                args=(proc, self.notify),
                daemon=True,
                name=f"cem-wait-{proc.pid}",
            ).start()
        handle = LocalHandle(spec["job_id"], spec["attempt"], Path(spec["work_dir"]), proc)
        self.active[(handle.job_id, handle.attempt)] = handle
        return handle

    def _fork(self, spec: dict[str, Any]) -> Child | None:
        if self.forks is None or not self.forks.alive():
            return None
        child = self.forks.fork(spec)
        if child is not None:
            self._fork_restarts = 0
        return child

    def _spawn_for(self, spec: dict[str, Any]) -> subprocess.Popen[bytes]:
        """A warm spare, else a fresh worker, given ``spec`` on its stdin."""
        proc = None
        while self.spares:
            candidate = self.spares.pop(0)
            if candidate.poll() is None:
                proc = candidate
                break
        if proc is None:
            proc = self._spawn(warm=False)
        assert proc.stdin is not None
        try:
            proc.stdin.write((json.dumps(spec) + "\n").encode())
            proc.stdin.close()
        except BrokenPipeError:
            pass  # it died meanwhile: poll() reports a crash and the attempt is retried
        return proc

    def shutdown(self) -> None:
        self.primer.stop()
        if self.forks is not None:
            self.forks.close()
        for proc in self.spares:
            if proc.poll() is None and proc.stdin is not None:
                with contextlib.suppress(OSError):
                    proc.stdin.close()  # an empty stdin tells a spare to exit
        deadline = time.monotonic() + 5.0
        for proc in self.spares:
            try:
                proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
        self.spares = []
