"""Warm-up inside a worker process (:mod:`cem_service.worker`): the imports, a spare's
preload of the examples' builds that the cache holds, and a job's own kernels before its
run, reported through ``warming`` and ``running`` (:mod:`cem_service.workfiles`)."""

from __future__ import annotations

import os
import select
import sys
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

from cem_service.workfiles import RUNNING, Warming

__all__ = ["imports", "load_kernels", "preload"]


def load_kernels(case: Any, work_dir: Path) -> None:
    """Load (or compile) the step build of ``case`` before its run, reporting it in
    ``warming``; a compile of these kernels in another process is waited for, then loaded."""
    from cem_core.compile_lock import load_or_compile, waiting_notice
    from cem_core.compiling import compile_count
    from cem_core.runner import compile_case

    warming = Warming(work_dir)

    def waiting(seconds: float, holder: str) -> None:
        warming.update(phase="waiting", holder=holder)

    def counted(kernels: int) -> None:
        warming.update(phase="compiling", kernels=kernels)

    with compile_count(counted), waiting_notice(waiting):
        load_or_compile(lambda: compile_case(case))
    (work_dir / RUNNING).touch()


def imports() -> None:
    """Import everything a run needs (the limits apply to the job, not to imports)."""
    import h5py  # noqa: F401

    import cem_core  # noqa: F401
    from cem_service import outputs  # noqa: F401


PRELOAD_AFTER_S = 2.0
"""A spare starts loading builds after this long without a job: while jobs come faster, it
would load builds that they may not use, on cores that the running jobs need."""


def _job_waiting(timeout: float = 0.0) -> bool:
    """A line (or the end) arrives on stdin within ``timeout``: the spare's job, or its
    retirement."""
    return bool(select.select([sys.stdin], [], [], timeout)[0])


def preload(
    threads: int,
    job_waiting: Callable[[float], bool] = _job_waiting,
    who: str = "spare",
    after: float = PRELOAD_AFTER_S,
) -> bool:
    """A spare's warm-up: after ``after`` seconds without a job, the examples' step builds
    that the cache holds, until a job comes (``job_waiting(timeout)``, asked between builds;
    one line on stderr, the workers' log, says how far it got). True if it got through."""
    from cem_core import warmup

    stopped: list[bool] = []
    if job_waiting(after):
        stopped.append(True)

    def stop() -> bool:
        if job_waiting(0.0):
            stopped.append(True)
        return bool(stopped)

    try:
        builds = warmup(threads, only_cached=True, stop=stop)
    except Exception:  # the job will load (or compile) its kernels itself
        traceback.print_exc()
        return True
    end = "then its job came" if stopped else "every cached example build"
    print(
        f"{who} {os.getpid()}: {builds} step builds loaded from the cache, {end}", file=sys.stderr
    )
    return not stopped
