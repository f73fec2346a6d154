"""cem_service: the CEM job service (OGC API – Processes 1.0 over a durable SQLite job table).

cem_service.settings     typed settings (CEM_* environment variables)
cem_service.db           SQLite connections (WAL, FULL sync, BEGIN IMMEDIATE)
cem_service.store        the job table: submit, claim, heartbeat, fenced finish, reap
cem_service.tokens       bearer tokens (sha256, constant-time compare)
cem_service.supervisor   the loop that moves jobs between the table and an executor
cem_service.executors    local worker processes (one per attempt: forked, or spares)
cem_service.forkserver   the pre-imported process that forks each job's process
cem_service.dask_executor  Dask distributed as the executor
cem_service.worker       the worker process: limits, cem_core.run, outputs, manifest
cem_service.warm         a worker's warm-up: imports, a spare's preload, a job's kernels
cem_service.workfiles    the files a worker reports through (warming, running, progress)
cem_service.primer       the background primer of the examples' step builds
cem_service.outputs      outputs derived from the trajectory, hashed into a manifest
cem_service.api          the FastAPI app (thin routes)
cem_service.cli          `cem serve`, `cem token create`
"""

from __future__ import annotations

from typing import Any

__all__ = ["__version__", "create_app"]

__version__ = "0.1.0"


def create_app(*args: Any, **kwargs: Any) -> Any:
    """Build the FastAPI app (imported lazily so the worker does not import FastAPI)."""
    from cem_service.api.app import create_app as _create

    return _create(*args, **kwargs)
