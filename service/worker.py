"""One job attempt in its own process: ``python -m cem_service.worker [--warm]``.

The process reads one JSON *spec* line from stdin, runs the case and exits; it never runs a
second job, so a crash, an out-of-memory or a Numba abort touches only its own attempt.
With ``--warm`` (a spare) it imports everything *before* reading stdin, then, after 2 s
without a job, loads the examples' step builds that the Numba cache holds (never
compiling) until its job arrives (:mod:`cem_service.warm`), so a supervisor can keep one
ready and hand it the next job without start-up delay.

Spec: ``{"job_id", "attempt", "case", "work_dir", "result_dir", "limits": Limits.to_dict(),
"live_interval_s"}``.
Before the run, the job loads or compiles its own step build (``warming``; compiles wait
for one another across processes, cem_core.compile_lock); the CPU limit and the
supervisor's wall-clock limit count from the end of that, the ``running`` file.

Protocol with the supervisor, all through files in ``work_dir`` (so it also works for a Dask
worker on another machine that shares the data directory; :mod:`cem_service.workfiles`):

- ``warming``, ``running``, ``progress``: how far the attempt is;
- ``live.json``: the P-H curve so far and the specimen at the latest sample
  (:class:`_Reporter`), replaced atomically at most every ``live_interval_s`` seconds, for
  the web page's live view (``GET /jobs/{id}/live``);
- ``cancel``: created by the supervisor; ``should_stop`` then answers True between chunks;
- ``outcome.json``: written last, atomically: ``{"status": "successful" | "failed" |
  "cancelled" | "crashed", "message", "failure", "manifest", "result_dir"}``.

On success the outputs are closed, hashed, fsync'ed, and their directory is renamed
(``os.replace``) from ``work_dir/out`` to ``result_dir``: a file is visible there only whole.
A process without ``outcome.json`` (killed, segfault) is a crash for the supervisor.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import json
import os
import resource
import shutil
import signal
import sys
import time
import traceback
from pathlib import Path
from typing import Any

from cem_service import warm
from cem_service.workfiles import write_atomic

__all__ = [
    "EXIT_DISK_FULL",
    "apply_limits",
    "die_with_parent",
    "execute",
    "limit_cpu",
    "main",
    "nice_to",
    "resource_cause",
    "run_spec",
]

PR_SET_PDEATHSIG = 1
EXIT_CRASHED = 3  # outcome.json says "crashed"
EXIT_DISK_FULL = 4  # no outcome.json: the disk was full even after the job's files went
LIVE_MAX_POINTS = 4096  # the live P-H curve is thinned to at most this many points


def die_with_parent(parent: int | None = None) -> None:
    """Ask Linux to SIGKILL us when our parent dies (no orphans after a server crash): the
    supervisor's process (CEM_PARENT_PID) unless ``parent`` is given."""
    if parent is None:
        parent = int(os.environ.get("CEM_PARENT_PID", "0"))
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except OSError:
        pass
    if parent and os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(70)


def nice_to(level: int) -> None:
    """Lower our CPU priority to ``level`` (a spare already did; raising it needs root)."""
    os.nice(max(0, level - os.nice(0)))


def apply_limits(limits: dict[str, Any]) -> None:
    """Memory (RLIMIT_AS), file size (RLIMIT_FSIZE) and a lower CPU priority (``nice``), so
    that the API answers quickly while jobs run; the CPU limit comes with the run
    (:func:`limit_cpu`)."""
    if limits.get("nice"):
        nice_to(int(limits["nice"]))
    if limits.get("memory_bytes"):
        resource.setrlimit(resource.RLIMIT_AS, (limits["memory_bytes"],) * 2)
    if limits.get("output_bytes"):
        resource.setrlimit(resource.RLIMIT_FSIZE, (limits["output_bytes"],) * 2)


def limit_cpu(limits: dict[str, Any]) -> None:
    """RLIMIT_CPU: ``cpu_s`` CPU seconds from now (the start of the run)."""
    if limits.get("cpu_s"):
        used = resource.getrusage(resource.RUSAGE_SELF)
        cpu = int(used.ru_utime + used.ru_stime + limits["cpu_s"]) + 1
        resource.setrlimit(resource.RLIMIT_CPU, (cpu, cpu + 5))


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class _Reporter:
    """``progress``, ``should_stop`` and ``watch`` callbacks for ``cem_core.run``."""

    def __init__(self, work_dir: Path, live_interval_s: float = 1.0) -> None:
        self.work_dir = work_dir
        self.live_interval_s = live_interval_s
        self.cancel = work_dir / "cancel"
        self.parent = os.getppid()
        self._last = 0.0
        self._last_live = 0.0
        # the live P-H curve: every ``stride``-th sample; the stride doubles when it is full
        self._ph: list[tuple[float, float, float]] = []
        self._stride, self._seen = 1, 0

    def watch(self, sample: Any) -> None:
        """Keep the P-H point; rewrite ``live.json`` when the last is old enough."""
        if sample.ph is not None:
            if self._seen % self._stride == 0:
                self._ph.append((sample.ph[0], sample.ph[1], sample.time))
                if len(self._ph) > LIVE_MAX_POINTS:
                    self._ph, self._stride = self._ph[::2], 2 * self._stride
            self._seen += 1
        now = time.monotonic()
        if now - self._last_live < self.live_interval_s:
            return
        self._last_live = now
        height, load, t = (list(c) for c in zip(*self._ph, strict=True)) if self._ph else ([],) * 3
        doc = {
            "step": sample.step,
            "time": sample.time,
            "interval_s": self.live_interval_s,  # how often a viewer may find it new
            "ph": {
                "height": height,
                "load": load,
                "time": t,
                "units": {"height": "cm", "load": "dyn/cm", "time": "s"},  # as ph-curve
            },
            "specimen": sample.specimen(),
        }
        # advisory, like progress: a full disk fails the job where its results are written
        with contextlib.suppress(OSError):
            write_atomic(self.work_dir / "live.json", json.dumps(doc), durable=False)

    def progress(self, step: int, total: int) -> None:
        now = time.monotonic()
        if now - self._last >= 0.2 or step >= total:
            self._last = now
            # progress is advisory: a full disk must fail the job where its results are
            # written (disk_full), not here
            with contextlib.suppress(OSError):
                write_atomic(self.work_dir / "progress", f"{step} {total}", durable=False)

    def should_stop(self) -> bool:
        return self.cancel.exists() or os.getppid() != self.parent


# Causes that end a job at once, found anywhere in an error's cause/context chain: h5py and
# numpy report them as OSError or MemoryError, often with the errno only in the text.
_RESOURCE_CAUSES: tuple[tuple[str, type[BaseException], int | None, str], ...] = (
    ("memory_limit", MemoryError, None, ""),
    ("disk_full", OSError, errno.ENOSPC, "No space left on device"),
    ("output_size_limit", OSError, errno.EFBIG, "File too large"),
)


def resource_cause(exc: BaseException | None) -> str | None:
    """``memory_limit``, ``disk_full`` or ``output_size_limit`` if ``exc`` (or an error in its
    cause/context chain) is an out-of-memory (RLIMIT_AS), an ENOSPC or an EFBIG (RLIMIT_FSIZE;
    Python ignores SIGXFSZ); else None."""
    seen = 0
    while exc is not None and seen < 10:
        for cause, kind, code, text in _RESOURCE_CAUSES:
            if isinstance(exc, kind) and (code is None or exc.errno == code):
                return cause
            if text and text in str(exc):
                return cause
        exc, seen = exc.__cause__ or exc.__context__, seen + 1
    return None


def _resource_outcome(cause: str, limits: dict[str, Any]) -> dict[str, Any]:
    what = {
        "memory_limit": f"the job needed more than its memory limit of "
        f"{limits.get('memory_bytes')} bytes",
        "disk_full": "the disk of the data directory is full; the job's files were deleted",
        "output_size_limit": f"a file reached the limit of {limits.get('output_bytes')} bytes",
    }[cause]
    return {"status": "failed", "failure": cause, "message": f"{cause}: {what}"}


def execute(spec: dict[str, Any]) -> dict[str, Any]:
    """Run one attempt (limits already applied); returns the outcome (also written to disk,
    unless the disk is full: then :func:`main` says so by its exit code)."""
    from cem_core import load_case, run
    from cem_core.errors import CaseError, NumericalError, RunCancelled
    from cem_service import outputs

    work_dir, result_dir = Path(spec["work_dir"]), Path(spec["result_dir"])
    out = work_dir / "out"
    shutil.rmtree(out, ignore_errors=True)
    reporter = _Reporter(work_dir, float(spec.get("live_interval_s", 1.0)))
    outcome: dict[str, Any]
    try:
        out.mkdir(parents=True)
        case = load_case(spec["case"])
        warm.load_kernels(case, work_dir)
        limit_cpu(spec["limits"])
        # the run's own cost, as cem sweep and cem converge count it (cem_core.members)
        cpu0, wall0 = time.process_time(), time.perf_counter()
        summary = run(
            case,
            out / "trajectory.h5",
            progress=reporter.progress,
            should_stop=reporter.should_stop,
            watch=reporter.watch,
        )
        cost = {"cpu_s": time.process_time() - cpu0, "wall_s": time.perf_counter() - wall0}
        outputs.derive(
            out,
            run_summary=summary.to_dict(),
            job={"id": spec["job_id"], "attempt": spec["attempt"], **cost},
        )
        files = outputs.manifest(out)
        for p in out.iterdir():
            with open(p, "rb") as f:
                os.fsync(f.fileno())
        _fsync_dir(out)
        result_dir.parent.mkdir(parents=True, exist_ok=True)
        os.replace(out, result_dir)
        _fsync_dir(result_dir.parent)
        outcome = {
            "status": "successful",
            "message": str(summary.message or "complete"),
            "manifest": files,
            "result_dir": str(result_dir),
        }
    except RunCancelled as exc:
        outcome = {"status": "cancelled", "message": f"cancelled: {exc}"}
    except CaseError as exc:
        outcome = {"status": "failed", "failure": "invalid_case", "message": str(exc)}
    except NumericalError as exc:
        outcome = {"status": "failed", "failure": exc.cause, "message": str(exc)}
    except Exception as exc:  # MemoryError included: see resource_cause
        # into the workers' log (the outcome keeps one clean line); under a small file-size
        # limit the log may refuse it, and the outcome must still be written
        with contextlib.suppress(OSError):
            traceback.print_exc()
        cause = resource_cause(exc)
        if cause is not None:
            outcome = _resource_outcome(cause, spec["limits"])
        else:
            tail = traceback.format_exception_only(exc)[-1].strip()
            outcome = {"status": "crashed", "failure": "worker_error", "message": tail[:500]}
        if cause == "disk_full":  # free the space first, or the outcome cannot be written
            shutil.rmtree(out, ignore_errors=True)
            shutil.rmtree(result_dir, ignore_errors=True)
    outcome["rlimit_as"] = resource.getrlimit(resource.RLIMIT_AS)[0]
    write_atomic(work_dir / "outcome.json", json.dumps(outcome))
    return outcome


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    die_with_parent()
    if os.environ.get("CEM_WORKER_NICE"):  # a spare waits at the jobs' priority
        nice_to(int(os.environ["CEM_WORKER_NICE"]))
    warm.imports()
    if "--warm" in argv:
        warm.preload(int(os.environ.get("NUMBA_NUM_THREADS", "1")))
    line = sys.stdin.readline()
    if not line.strip():
        return 0  # the supervisor closed our stdin without a job: a spare retired
    return run_spec(json.loads(line))


def run_spec(spec: dict[str, Any]) -> int:
    """Run the attempt of ``spec`` in this process (limits applied here); the exit code."""
    work_dir = Path(spec["work_dir"])
    try:
        work_dir.mkdir(parents=True, exist_ok=True)
        write_atomic(work_dir / "pid", str(os.getpid()))
        apply_limits(spec.get("limits", {}))
        outcome = execute(spec)
    except OSError as exc:  # the pid or the outcome file could not be written
        if resource_cause(exc) != "disk_full":
            raise
        shutil.rmtree(work_dir / "out", ignore_errors=True)
        return EXIT_DISK_FULL
    return 0 if outcome["status"] != "crashed" else EXIT_CRASHED


if __name__ == "__main__":
    code = main()
    # The outcome is on disk: skip the interpreter's teardown (about 0.25 s with Numba and
    # LLVM loaded), which the supervisor would otherwise wait for before settling the job.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
