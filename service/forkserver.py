"""The fork server: each job's process forked from one interpreter that has imported
everything, so a job does not pay the second of CPU that a fresh interpreter spends on
imports (most of a small job's cost).

``python -m cem_service.forkserver`` (started by the local executor, at the jobs' nice)
imports what a run needs and never runs a job itself. It reads one JSON spec per line on
stdin and forks a child per spec, which runs the attempt exactly as a spawned worker
would (:func:`cem_service.worker.run_spec`: its own limits, files and outcome) and exits;
so an attempt still has its own process and a crash touches only it. On stdout it answers
``forked <pid>`` for each spec, in order, and ``ended <pid> <returncode>`` (negative: the
signal) when it reaps a child. Children die with it (``PR_SET_PDEATHSIG``), and it with
the server. When no Numba thread runs (1 thread per worker), it also loads the examples'
step builds that the cache holds, once, after 2 s without a job: a child starts with them
loaded. With more threads it loads nothing: Numba's OpenMP layer refuses to run in a
child of a process that started it.

:class:`ForkServer` is the executor's side; :class:`Child` stands for a forked attempt
where the executor would hold a ``subprocess.Popen``.
"""

from __future__ import annotations

import contextlib
import json
import os
import queue
import select
import signal
import subprocess
import sys
import threading
import traceback
from pathlib import Path
from typing import Any

__all__ = ["Child", "ForkServer", "main"]

FORK_TIMEOUT_S = 30.0  # a fork server that does not answer a spec by then is replaced


class Child:
    """A job's process forked by the fork server: the part of ``Popen`` the executor uses."""

    def __init__(self, pid: int) -> None:
        self.pid = pid
        self.returncode: int | None = None
        self._ended = threading.Event()

    def ended(self, returncode: int) -> None:
        self.returncode = returncode
        self._ended.set()

    def poll(self) -> int | None:
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        if not self._ended.wait(timeout):
            raise subprocess.TimeoutExpired(f"forked job {self.pid}", timeout or 0.0)
        assert self.returncode is not None
        return self.returncode

    def _signal(self, sig: int) -> None:
        if self.returncode is None:  # not reaped yet, so the pid is still this child's
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.pid, sig)

    def terminate(self) -> None:
        self._signal(signal.SIGTERM)

    def kill(self) -> None:
        self._signal(signal.SIGKILL)


class ForkServer:
    """The fork server process of a local executor."""

    def __init__(self, env: dict[str, str], log_path: Path) -> None:
        with open(log_path, "ab") as log:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "cem_service.forkserver"],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=log,
                env=env,
                close_fds=True,
            )
        self.children: dict[int, Child] = {}
        self._forked: queue.Queue[Child] = queue.Queue()
        self._lock = threading.Lock()
        self._reader = threading.Thread(target=self._read, daemon=True, name="cem-forkserver")
        self._reader.start()

    def alive(self) -> bool:
        return self.proc.poll() is None

    def fork(self, spec: dict[str, Any]) -> Child | None:
        """A child running ``spec``, or None if the fork server is gone or does not answer."""
        assert self.proc.stdin is not None
        try:
            self.proc.stdin.write((json.dumps(spec) + "\n").encode())
            self.proc.stdin.flush()
            return self._forked.get(timeout=FORK_TIMEOUT_S)
        except (OSError, queue.Empty):
            self.close()
            return None

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for raw in self.proc.stdout:
            word, *args = raw.decode(errors="replace").split() or [""]
            if word == "forked" and len(args) == 1:
                child = Child(int(args[0]))
                with self._lock:
                    self.children[child.pid] = child
                self._forked.put(child)
            elif word == "ended" and len(args) == 2:
                with self._lock:
                    child = self.children.pop(int(args[0]))
                child.ended(int(args[1]))
        # the fork server is gone: so are its children (they die with it)
        with self._lock:
            left, self.children = list(self.children.values()), {}
        for child in left:
            child.ended(-signal.SIGKILL)

    def close(self) -> None:
        """Stop the fork server (its children die with it) and reap it."""
        if self.proc.poll() is None:
            with contextlib.suppress(OSError):
                assert self.proc.stdin is not None
                self.proc.stdin.close()  # the end of stdin tells it to exit
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        self.proc.wait()
        self._reader.join(5)
        for pipe in (self.proc.stdin, self.proc.stdout):
            if pipe is not None:
                with contextlib.suppress(OSError):
                    pipe.close()


# ---- the fork server process -------------------------------------------------------------


class _Lines:
    """Whole lines from a file descriptor, without the buffering that would hide a
    waiting line from ``select``."""

    def __init__(self, fd: int) -> None:
        self.fd = fd
        self.buf = b""
        self.eof = False

    def waiting(self, timeout: float) -> bool:
        """A line (or the end) is there, or arrives within ``timeout``."""
        return b"\n" in self.buf or self.eof or bool(select.select([self.fd], [], [], timeout)[0])

    def read(self) -> bytes | None:
        """The next line (reading until it is whole), or None at the end."""
        while b"\n" not in self.buf:
            data = os.read(self.fd, 1 << 16)
            if not data:
                self.eof = True
                return None
            self.buf += data
        line, _, self.buf = self.buf.partition(b"\n")
        return line


def _child(spec: dict[str, Any], server: int, wake: tuple[int, int]) -> None:
    """In the forked child: undo the fork server's plumbing, run the attempt, exit."""
    code = 70
    try:
        signal.set_wakeup_fd(-1)
        signal.signal(signal.SIGCHLD, signal.SIG_DFL)
        for fd in wake:
            os.close(fd)
        devnull = os.open(os.devnull, os.O_RDONLY)
        os.dup2(devnull, 0)
        os.dup2(2, 1)  # stdout is the fork server's answers: the child writes to the log
        from cem_service.worker import die_with_parent, run_spec

        die_with_parent(server)
        code = run_spec(spec)
    except BaseException:
        traceback.print_exc()
    finally:
        sys.stderr.flush()
        os._exit(code)


def _reap(out: Any) -> int:
    """Reap the children that ended, telling the executor; how many there were."""
    reaped = 0
    while True:
        try:
            pid, status = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return reaped
        if pid == 0:
            return reaped
        out.write(f"ended {pid} {os.waitstatus_to_exitcode(status)}\n")
        out.flush()
        reaped += 1


def serve() -> None:
    """The fork server's loop (see the module's doc)."""
    from cem_service import warm

    warm.imports()
    wake = os.pipe()
    for fd in wake:
        os.set_blocking(fd, False)
    signal.set_wakeup_fd(wake[1])
    signal.signal(signal.SIGCHLD, lambda signum, frame: None)
    lines, out = _Lines(0), sys.stdout
    # loading builds starts Numba's threading layer (see the module's doc)
    preloaded = int(os.environ.get("NUMBA_NUM_THREADS", "1")) > 1
    children = 0
    while True:
        # idle (no child, no job) for PRELOAD_AFTER_S: load the examples' builds meanwhile
        timeout = warm.PRELOAD_AFTER_S if not preloaded and children == 0 else None
        ready = [0] if lines.waiting(0) else select.select([0, wake[0]], [], [], timeout)[0]
        if not ready:
            preloaded = warm.preload(1, lines.waiting, who="fork server", after=0.0)
            continue
        if wake[0] in ready:
            with contextlib.suppress(BlockingIOError):
                while os.read(wake[0], 512):
                    pass
            children -= _reap(out)
        if 0 in ready:
            line = lines.read()
            if line is None:
                return  # the executor closed our stdin: children die with us
            spec = json.loads(line)
            out.flush()
            pid = os.fork()
            if pid == 0:
                _child(spec, os.getppid(), wake)
            out.write(f"forked {pid}\n")
            out.flush()
            children += 1 - _reap(out)


def main() -> int:
    from cem_service.worker import die_with_parent, nice_to

    die_with_parent()
    if os.environ.get("CEM_WORKER_NICE"):
        nice_to(int(os.environ["CEM_WORKER_NICE"]))
    serve()
    return 0


if __name__ == "__main__":
    sys.exit(main())
