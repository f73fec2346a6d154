"""The files through which a worker tells the supervisor how its attempt goes.

All live in the attempt's ``work_dir`` (so they also work for a Dask worker on another host
that shares the data directory) and are replaced atomically, so a reader never sees half:

- ``warming``: while the job's kernels load or compile, before its run; JSON
  ``{"phase": "loading" | "compiling" | "waiting", "kernels": compiled so far, "holder":
  the pid compiling when waiting}``;
- ``running``: created when the kernels are ready and the run starts; the wall-clock limit
  counts from here;
- ``progress``: ``"<step> <total>"`` of the run, at most every 0.2 s;
- ``outcome.json``: written last (see :mod:`cem_service.worker`).
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path
from typing import Any

__all__ = ["RUNNING", "WARMING", "Warming", "read_warming", "warming_message", "write_atomic"]

WARMING, RUNNING = "warming", "running"


def write_atomic(path: Path, text: str, durable: bool = True) -> None:
    """Write ``text`` to a temporary name, then rename it over ``path`` (readers never see a
    partial file); ``durable`` also fsyncs it first."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(text)
        if durable:
            f.flush()
            os.fsync(f.fileno())
    os.replace(tmp, path)


class Warming:
    """The worker's side of ``warming``: rewritten whenever its phase or count changes."""

    def __init__(self, work_dir: Path) -> None:
        self.path = work_dir / WARMING
        self.state: dict[str, Any] = {"phase": "loading", "kernels": 0}
        self._write()

    def update(self, **change: Any) -> None:
        if any(self.state.get(k) != v for k, v in change.items()):
            self.state.update(change)
            self._write()

    def _write(self) -> None:
        # advisory, like progress: a full disk fails the job where its results are written
        with contextlib.suppress(OSError):
            write_atomic(self.path, json.dumps(self.state), durable=False)


def read_warming(work_dir: Path) -> dict[str, Any] | None:
    """The ``warming`` state, if the worker wrote one and its run has not begun."""
    if (work_dir / RUNNING).exists():
        return None
    try:
        state = json.loads((work_dir / WARMING).read_text())
    except (OSError, ValueError):
        return None
    return state if isinstance(state, dict) else None


def warming_message(state: dict[str, Any]) -> str:
    """The job's status message while it warms."""
    phase, kernels = state.get("phase"), int(state.get("kernels") or 0)
    if phase == "waiting":
        return "warming: waiting for another process that is compiling these kernels"
    if phase == "compiling":
        noun = "kernel" if kernels == 1 else "kernels"
        return f"warming: compiling the kernels of this scene ({kernels} {noun} compiled)"
    return "warming: loading the kernels of this scene from the cache"
