"""The background primer: the examples' step builds compiled into the Numba cache once per
version of the kernels, so that jobs like the cases users start from load them at once.

``python -m cem_service.primer THREADS [STATUS]`` compiles them (cem_core.warmup; each
compile waits for any other process's, cem_core.compile_lock), then writes a marker into the
cache; ``STATUS`` gets its progress as JSON ``{"done", "cases", "kernels"}``.

:class:`Primer` runs it for the local executor, only while no job runs: a job that starts
stops it (and its compile lock with it), so that the job compiles its own scene at once
instead of waiting for the examples'. It starts again after ``IDLE_S`` without a job, until
the marker exists, and is reaped when it ends.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

__all__ = ["IDLE_S", "Primer", "main", "primed_marker"]

IDLE_S = 5.0  # the workers' idle time before the primer starts (again)
log = logging.getLogger("cem_service.primer")


def primed_marker(cache_dir: str | Path, threads: int | str) -> Path:
    """The file that says the examples' builds at ``threads`` are in ``cache_dir`` (those
    of all parts with CEM_BUILD=all, cem_core.jit.FULL_BUILD)."""
    from cem_core.jit import FULL_BUILD

    return Path(cache_dir) / f".primed-{threads}{'-all' if FULL_BUILD else ''}"


class Primer:
    """The primer process of a local executor (see the module's doc)."""

    def __init__(
        self, env: dict[str, str], log_path: Path, status_path: Path, enabled: bool
    ) -> None:
        from cem_core.jit import kernel_cache_dir

        self.env = env
        self.threads = env["NUMBA_NUM_THREADS"]
        self.marker = primed_marker(kernel_cache_dir(env["NUMBA_CACHE_DIR"]), self.threads)
        self.log_path = log_path
        self.status_path = status_path
        self.enabled = enabled
        self.proc: subprocess.Popen[bytes] | None = None
        self.failed = False  # it ended with an error: not again until the server restarts
        self.idle_since = float("-inf")  # a fresh server starts it at once

    def maintain(self, busy: bool) -> None:
        """Reap an ended primer; stop it while ``busy`` (a job runs); else start it when
        the workers were idle long enough and the cache is not primed yet."""
        if self.proc is not None and self.proc.poll() is not None:
            if self.proc.returncode != 0:
                self.failed = True
                log.warning(
                    "the Numba primer exited with %s; see the workers' log", self.proc.returncode
                )
            self.proc = None
        now = time.monotonic()
        if busy:
            self.stop()
            self.idle_since = now
            return
        if (
            self.proc is None
            and self.enabled
            and not self.failed
            and now - self.idle_since >= IDLE_S
            and not self.marker.exists()
        ):
            self.status_path.unlink(missing_ok=True)
            cmd = [sys.executable, "-m", "cem_service.primer", self.threads, str(self.status_path)]
            with open(self.log_path, "ab") as out:
                self.proc = subprocess.Popen(
                    cmd,
                    stdin=subprocess.DEVNULL,
                    stdout=out,
                    stderr=out,
                    env=self.env,
                    close_fds=True,
                )

    def stop(self) -> None:
        """Kill a running primer and reap it; its compile lock goes with it."""
        if self.proc is not None:
            if self.proc.poll() is None:
                self.proc.kill()
            self.proc.wait()
            self.proc = None

    def progress(self) -> dict[str, Any] | None:
        """While it runs: ``{"cases", "done", "kernels", "progress"}`` (percent of cases)."""
        if self.proc is None:
            return None
        try:
            state = dict(json.loads(self.status_path.read_text()))
        except (OSError, ValueError):
            state = {}
        cases, done = int(state.get("cases") or 0), int(state.get("done") or 0)
        return {
            "cases": cases,
            "done": done,
            "kernels": int(state.get("kernels") or 0),
            "progress": int(100 * done / cases) if cases else 0,
        }


def prime(threads: int, status: Path | None) -> None:
    """Compile the examples' step builds at ``threads`` unless this cache's marker exists."""
    from cem_core.compiling import compile_count
    from cem_core.jit import CACHE_DIR
    from cem_core.warmup import warmup, warmup_cases
    from cem_service.workfiles import write_atomic

    marker = primed_marker(CACHE_DIR, threads)
    if marker.exists():
        return
    cases = warmup_cases(threads)
    state = {"done": 0, "cases": len(cases), "kernels": 0}

    def report(**change: int) -> None:
        state.update(change)
        if status is not None:
            with contextlib.suppress(OSError):
                write_atomic(status, json.dumps(state), durable=False)

    report()
    with compile_count(lambda kernels: report(kernels=kernels)):
        warmup(threads, cases, lambda name, seconds: report(done=state["done"] + 1))
    marker.write_text(time.strftime("%Y-%m-%dT%H:%M:%S"))


def main(argv: list[str] | None = None) -> int:
    from cem_service.worker import die_with_parent, nice_to

    argv = sys.argv[1:] if argv is None else argv
    die_with_parent()
    if os.environ.get("CEM_WORKER_NICE"):
        nice_to(int(os.environ["CEM_WORKER_NICE"]))
    prime(int(argv[0]) if argv else 1, Path(argv[1]) if len(argv) > 1 else None)
    return 0


if __name__ == "__main__":
    sys.exit(main())
