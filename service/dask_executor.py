"""Dask distributed as the executor for many machines; the job table stays the truth.

The Dask scheduler keeps no persistent state (dask/distributed#1072), so Dask only executes:
the supervisor claims a job in the table, submits :func:`run_attempt` with the attempt's spec,
and settles the outcome with the same fenced writes as the local executor. The task starts
the same worker subprocess (with the same limits) on the Dask worker's host; that process
writes into the shared data directory and the task returns only the outcome and manifest.

A Dask worker that dies takes its task with it. With ``allowed-failures = 0`` the scheduler
does not rerun the task behind our back: the future fails with ``KilledWorker``, the
supervisor counts a crashed attempt and requeues the job, whose next claim gets attempt n+1.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cem_service.executors import read_outcome, worker_env
from cem_service.settings import Settings

__all__ = ["DaskExecutor", "run_attempt"]


def run_attempt(spec: dict[str, Any], env_extra: dict[str, str]) -> dict[str, Any]:
    """Dask task: run one attempt in a worker subprocess and return its outcome."""
    work_dir = Path(spec["work_dir"])
    work_dir.mkdir(parents=True, exist_ok=True)
    (work_dir / "dask_worker_pid").write_text(str(os.getpid()))
    env = {**os.environ, **env_extra, "CEM_PARENT_PID": str(os.getpid())}
    proc = subprocess.Popen([sys.executable, "-m", "cem_service.worker"],
                            stdin=subprocess.PIPE, env=env, close_fds=True)
    assert proc.stdin is not None
    import json

    proc.stdin.write((json.dumps(spec) + "\n").encode())
    proc.stdin.close()
    while True:
        try:
            rc = proc.wait(timeout=0.2)
            break
        except subprocess.TimeoutExpired:
            if (work_dir / "kill").exists():
                proc.kill()
            elif (work_dir / "terminate").exists():
                proc.terminate()
    return read_outcome(work_dir, rc)


@dataclass
class DaskHandle:
    job_id: str
    attempt: int
    work_dir: Path
    future: Any
    started: float = field(default_factory=time.monotonic)

    def poll(self) -> dict[str, Any] | None:
        if not self.future.done():
            return None
        if self.future.status == "finished":
            return dict(self.future.result())
        try:
            exc = self.future.exception(timeout=1)
        except Exception as err:
            exc = err
        name = type(exc).__name__
        return {"status": "crashed", "failure": "dask_" + name,
                "message": f"Dask task failed: {name}: {exc}"[:500]}

    def request_stop(self) -> None:
        (self.work_dir / "cancel").touch()

    def terminate(self) -> None:
        (self.work_dir / "terminate").touch()

    def kill(self) -> None:
        (self.work_dir / "kill").touch()
        self.future.cancel()


class DaskExecutor:
    """Submits attempts to a Dask scheduler (or to a LocalCluster it starts itself)."""

    def __init__(self, settings: Settings) -> None:
        import dask
        from distributed import Client, LocalCluster

        self.settings = settings
        self.cluster = None
        dask.config.set({"distributed.scheduler.allowed-failures": 0})
        if settings.scheduler:
            self.client = Client(settings.scheduler, timeout=30)
        else:
            self.cluster = LocalCluster(n_workers=max(1, settings.workers), threads_per_worker=1,
                                        processes=True, dashboard_address=None)
            self.client = Client(self.cluster)
        env = worker_env(settings)
        self.env_extra = {k: env[k] for k in ("NUMBA_CACHE_DIR", "NUMBA_NUM_THREADS",
                                              "OMP_NUM_THREADS", "NUMBA_THREADING_LAYER",
                                              "PYTHONUNBUFFERED")}
        self.active: dict[tuple[str, int], DaskHandle] = {}
        self._slots = 0
        self._slots_at = float("-inf")

    def _total_slots(self) -> int:
        if time.monotonic() - self._slots_at > 1.0:
            try:
                workers = self.client.scheduler_info(n_workers=-1)["workers"]
                self._slots = sum(int(w.get("nthreads", 1)) for w in workers.values())
            except Exception:
                self._slots = 0
            self._slots_at = time.monotonic()
        return self._slots

    def capacity(self) -> int:
        self.active = {k: h for k, h in self.active.items() if not h.future.done()}
        return max(0, self._total_slots() - len(self.active))

    def start(self, spec: dict[str, Any]) -> DaskHandle:
        key = f"cem-{spec['job_id']}-{spec['attempt']}"
        future = self.client.submit(run_attempt, spec, self.env_extra, key=key, pure=False,
                                    retries=0)
        handle = DaskHandle(spec["job_id"], spec["attempt"], Path(spec["work_dir"]), future)
        self.active[(handle.job_id, handle.attempt)] = handle
        return handle

    def maintain(self) -> None:
        return None

    def shutdown(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()
