"""Dask distributed as the executor for many machines; the job table stays the truth.

The Dask scheduler keeps no persistent state (dask/distributed#1072), so Dask only executes:
the supervisor claims a job in the table, submits :func:`run_attempt` with the attempt's spec
under the key :func:`attempt_key` ``(job, attempt)``, and settles the outcome with the same
fenced writes as the local executor. The task starts the same worker subprocess (with the
same limits) on the Dask worker's host; that process writes into the shared data directory
and the task returns only the outcome and manifest, and the Dask worker it ran on
(``ran_on``, kept in the attempts table).

Two things Dask does behind our back are made explicit here, whatever the scheduler's
configuration:

- A Dask worker that dies takes its task with it, and the scheduler reruns the task
  elsewhere under the same key. The rerun finds the marker that the first run left in the
  attempt's directory and, instead of running again, returns a ``crashed`` outcome (or the
  first run's outcome, if it had ended and only the answer was lost), so the supervisor
  counts the crash and requeues the job as attempt n+1.
- A task that is executing cannot be interrupted by Dask: when its client (our server) dies
  or cancels it, the scheduler forgets it but the worker runs it to the end. The task
  therefore watches, every 0.2 s, that the worker still wants it and that its directory
  still exists (a restarted server deletes the directories of attempts it requeued), and
  kills its subprocess when either is gone.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cem_service.executors import read_outcome, worker_env
from cem_service.settings import Settings

__all__ = ["DaskExecutor", "attempt_key", "run_attempt"]

MARKER = "dask_task"  # {"worker", "host", "pid"} of the task's first run, created exclusively
POLL_S = 0.2


def attempt_key(job_id: str, attempt: int) -> str:
    """The Dask key of one attempt: a rerun of the same attempt has the same key."""
    return f"cem-{job_id}-{attempt}"


def _dask_worker() -> Any:
    """The Dask worker running this task, or None outside one (a direct call)."""
    from distributed import get_worker

    try:
        return get_worker()
    except ValueError:
        return None


def _claim(work_dir: Path, worker: Any) -> dict[str, Any] | None:
    """Create the marker of this attempt's first run; the earlier run's marker if one exists.
    ``FileNotFoundError`` if the directory is gone (the attempt was discarded)."""
    me = {
        "worker": getattr(worker, "address", None),
        "host": socket.gethostname(),
        "pid": os.getpid(),
    }
    try:
        fd = os.open(work_dir / MARKER, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    except FileExistsError:
        try:
            return dict(json.loads((work_dir / MARKER).read_text()))
        except (OSError, ValueError):
            return {}
    with os.fdopen(fd, "w") as f:
        json.dump(me, f)
    return None


def _wanted(worker: Any, key: str) -> bool:
    """False once the scheduler has released the task (its client died or cancelled it)."""
    if worker is None:
        return True
    ts = worker.state.tasks.get(key)
    return ts is not None and ts.state != "cancelled"


def run_attempt(spec: dict[str, Any], env_extra: dict[str, str]) -> dict[str, Any]:
    """Dask task: run one attempt in a worker subprocess and return its outcome."""
    work_dir = Path(spec["work_dir"])
    worker = _dask_worker()
    try:
        earlier = _claim(work_dir, worker)
    except FileNotFoundError:
        return {"status": "cancelled", "message": "the attempt was discarded before it ran"}
    if earlier is not None:
        if (work_dir / "outcome.json").exists():  # the first run ended; only its answer was lost
            return read_outcome(work_dir, None)
        where = f"{earlier.get('worker')} (pid {earlier.get('pid')} on {earlier.get('host')})"
        return {
            "status": "crashed",
            "failure": "dask_worker_lost",
            "message": f"the Dask worker {where} running this attempt was lost",
            "ran_on": earlier.get("worker"),
        }
    key = attempt_key(spec["job_id"], spec["attempt"])
    env = {**os.environ, **env_extra, "CEM_PARENT_PID": str(os.getpid())}
    proc = subprocess.Popen(
        [sys.executable, "-m", "cem_service.worker"], stdin=subprocess.PIPE, env=env, close_fds=True
    )
    assert proc.stdin is not None
    proc.stdin.write((json.dumps(spec) + "\n").encode())
    proc.stdin.close()
    while True:
        try:
            rc = proc.wait(timeout=POLL_S)
            break
        except subprocess.TimeoutExpired:
            stale = not work_dir.is_dir() or not _wanted(worker, key)
            if stale or (work_dir / "kill").exists():
                proc.kill()
            elif (work_dir / "terminate").exists():
                proc.terminate()
    return {**read_outcome(work_dir, rc), "ran_on": getattr(worker, "address", None)}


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
        return {
            "status": "crashed",
            "failure": "dask_" + name,
            "message": f"Dask task failed: {name}: {exc}"[:500],
        }

    def request_stop(self) -> None:
        (self.work_dir / "cancel").touch()

    def terminate(self) -> None:
        (self.work_dir / "terminate").touch()

    def kill(self) -> None:
        (self.work_dir / "kill").touch()
        self.future.cancel()


def connect(scheduler: str) -> Any:
    """A client of ``scheduler``: an address (``tcp://host:8786``) or the path of the file
    that ``dask scheduler --scheduler-file`` writes."""
    from distributed import Client

    if Path(scheduler).is_file():
        return Client(scheduler_file=scheduler, timeout=30)
    return Client(scheduler, timeout=30)


class DaskExecutor:
    """Submits attempts to a Dask scheduler (or to a LocalCluster it starts itself)."""

    def __init__(self, settings: Settings) -> None:
        from distributed import Client, LocalCluster

        self.settings = settings
        self.cluster = None
        if settings.scheduler:
            self.client = connect(settings.scheduler)
        else:
            self.cluster = LocalCluster(
                n_workers=max(1, settings.workers),
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
            )
            self.client = Client(self.cluster)
        env = worker_env(settings)
        self.env_extra = {
            k: env[k]
            for k in (
                "NUMBA_CACHE_DIR",
                "NUMBA_NUM_THREADS",
                "OMP_NUM_THREADS",
                "NUMBA_THREADING_LAYER",
                "PYTHONUNBUFFERED",
            )
        }
        self.active: dict[tuple[str, int], DaskHandle] = {}
        self.workers = 0  # Dask workers in the cluster, as last seen
        self._slots = 0  # their threads: attempts that can run at once
        self._seen_at = float("-inf")
        self._refresh()

    def _refresh(self) -> None:
        """Ask the scheduler for its workers, at most once a second."""
        if time.monotonic() - self._seen_at <= 1.0:
            return
        try:
            workers = self.client.scheduler_info(n_workers=-1)["workers"]
        except Exception:
            workers = {}
        self.workers = len(workers)
        self._slots = sum(int(w.get("nthreads", 1)) for w in workers.values())
        self._seen_at = time.monotonic()

    def capacity(self) -> int:
        self.active = {k: h for k, h in self.active.items() if not h.future.done()}
        self._refresh()
        return max(0, self._slots - len(self.active))

    def start(self, spec: dict[str, Any]) -> DaskHandle:
        key = attempt_key(spec["job_id"], spec["attempt"])
        future = self.client.submit(
            run_attempt, spec, self.env_extra, key=key, pure=False, retries=0
        )
        handle = DaskHandle(spec["job_id"], spec["attempt"], Path(spec["work_dir"]), future)
        self.active[(handle.job_id, handle.attempt)] = handle
        return handle

    def maintain(self) -> None:
        return None

    def shutdown(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()
