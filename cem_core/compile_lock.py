"""One compile at a time per kernel cache, across processes.

Numba compiles a kernel that is not in the cache (a *miss*) and then saves it there. Two
processes that miss the same kernels at once (``cem serve``'s primer, a spare and a job, or
a ``cem run`` beside the server) would each spend minutes compiling them. So every compile
of a cached function holds an exclusive ``flock`` on ``compile.lock`` in the cache
directory, from the first miss until Numba has saved the result (the end of its outermost
compiler lock), and a process that finds the lock taken waits for it. The kernel frees the
lock of a process that dies. (Functions without ``cache=True`` compile without it.)

:func:`load_or_compile` goes further for a build that can be repeated (``compile_case``):
it does not compile while another process does, but waits, then repeats the build, which
loads what the other process saved. :func:`cached_only` never compiles at all (a spare that
preloads what the cache holds). Each compile is logged to ``compile.log`` beside the lock.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TypeVar

from numba.core import event
from numba.core.caching import NullCache

__all__ = ["CacheMiss", "cached_only", "hold", "install", "load_or_compile", "waiting_notice"]

LOCK_NAME = "compile.lock"
LOG_NAME = "compile.log"
_POLL_S = 0.1  # a waiter tries the lock this often (and tells its notices how long it waited)

T = TypeVar("T")


class CacheMiss(Exception):
    """A kernel is not in the cache where only loading was allowed (:func:`cached_only`)."""


class _Busy(Exception):
    """Another process holds the compile lock (inside :func:`load_or_compile`)."""


class _Gate(event.Listener):
    """Takes the lock at a compile's first miss and frees it when Numba has saved the result.

    Listens to ``numba:compile`` (a miss being compiled; nested for the callees a kernel's
    typing compiles) and ``numba:compiler_lock`` (Numba's in-process lock, whose outermost
    release comes after the cache is written). Refusing a compile means raising from the
    start event of the outermost miss, before any work; Numba then still sends its end event.
    """

    def __init__(self, cache_dir: str) -> None:
        self.dir = Path(cache_dir)
        self.fd: int | None = None
        self.owner: int | None = None  # the thread that holds the flock
        self.pinned = 0  # open hold() blocks
        self.local = threading.local()
        self.waiters: list[Callable[[float, str], None]] = []

    def _state(self) -> Any:
        s = self.local
        if not hasattr(s, "depth"):
            s.depth, s.locks, s.mode, s.started, s.saved = 0, 0, "block", [], []
        return s

    # ---- the flock ------------------------------------------------------------------------
    def _open(self) -> int | None:
        if self.fd is None:
            try:
                self.dir.mkdir(parents=True, exist_ok=True)
                self.fd = os.open(self.dir / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o666)
            except OSError:  # a read-only cache: Numba cannot save there either
                return None
        return self.fd

    def try_lock(self) -> bool:
        fd = self._open()
        if fd is None or self.owner is not None:
            return True
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return False
        self.owner = threading.get_ident()
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)  # for the waiters' notices
        return True

    def lock(self) -> None:
        """Take the lock, telling each waiting notice how long we have waited."""
        started = time.monotonic()
        while not self.try_lock():
            holder = self.holder()
            for notice in self.waiters:
                notice(time.monotonic() - started, holder)
            time.sleep(_POLL_S)

    def unlock(self) -> None:
        if self.fd is not None and self.owner is not None:
            fcntl.flock(self.fd, fcntl.LOCK_UN)
        self.owner = None

    def forget(self) -> None:
        """In a forked child: the parent's lock is not ours (and unlocking the inherited
        descriptor would free it for the parent), so drop it and open our own."""
        if self.fd is not None:
            os.close(self.fd)
        self.fd, self.owner, self.pinned = None, None, 0
        self.local = threading.local()

    def holder(self) -> str:
        """The pid that the process holding the lock wrote into it ('' if unknown)."""
        try:
            return (self.dir / LOCK_NAME).read_text().strip()
        except OSError:
            return ""

    # ---- the events -----------------------------------------------------------------------
    def on_start(self, ev: event.Event) -> None:
        s = self._state()
        if ev.kind == "numba:compiler_lock":
            s.locks += 1
            return
        dispatcher = ev.data["dispatcher"]
        cached = not isinstance(getattr(dispatcher, "_cache", None), NullCache)
        if cached and s.depth == 0:
            name = dispatcher.py_func.__qualname__
            if s.mode == "cached":
                raise CacheMiss(name)
            if not self.try_lock():
                if s.mode == "retry":
                    raise _Busy(name)
                self.lock()
        elif cached and not self.try_lock():  # inside an uncached function's compile
            self.lock()
        s.depth += 1
        s.started.append((time.time(), time.perf_counter(), cached))

    def on_end(self, ev: event.Event) -> None:
        s = self._state()
        if ev.kind == "numba:compiler_lock":
            s.locks -= 1
            if s.saved:  # Numba releases a compile's lock once it has saved the result
                self._log(s.saved)
                s.saved = []
            mine = self.owner == threading.get_ident()
            if s.locks <= 0 and s.depth == 0 and mine and not self.pinned:
                self.unlock()
            return
        if s.depth == 0:  # the start was refused
            return
        s.depth -= 1
        began, clock, cached = s.started.pop()
        if not cached:  # a function without cache=True writes nothing to share
            return
        name = ev.data["dispatcher"].py_func.__qualname__
        types = ",".join(str(t) for t in ev.data["args"])
        s.saved.append(
            f"start={began:.3f} pid={os.getpid()} depth={s.depth} "
            f"seconds={time.perf_counter() - clock:.3f} {name}({types})\n"
        )

    def _log(self, lines: list[str]) -> None:
        """One line per kernel compiled and saved: start (Unix time), process, nesting depth,
        seconds, kernel(argument types)."""
        with contextlib.suppress(OSError), open(self.dir / LOG_NAME, "a", encoding="utf-8") as f:
            f.write("".join(lines))


_GATE: _Gate | None = None


def install(cache_dir: str) -> None:
    """Guard every compile of this process with the lock of ``cache_dir`` (once)."""
    global _GATE
    if _GATE is None:
        _GATE = _Gate(cache_dir)
        event.register("numba:compile", _GATE)
        event.register("numba:compiler_lock", _GATE)
        os.register_at_fork(after_in_child=_GATE.forget)


def _gate() -> _Gate:
    if _GATE is None:
        raise RuntimeError("cem_core.jit installs the compile lock; import it first")
    return _GATE


@contextlib.contextmanager
def _mode(mode: str) -> Iterator[None]:
    s = _gate()._state()
    before, s.mode = s.mode, mode
    try:
        yield
    finally:
        s.mode = before


@contextlib.contextmanager
def hold() -> Iterator[None]:
    """Hold the lock for the whole block (waiting for it first): compiles in the block need
    not take it, and no other process compiles meanwhile."""
    gate = _gate()
    gate.lock()
    gate.pinned += 1
    try:
        yield
    finally:
        gate.pinned -= 1
        if gate.pinned == 0:
            gate.unlock()


@contextlib.contextmanager
def cached_only() -> Iterator[None]:
    """Within the block, a kernel that is not cached raises :class:`CacheMiss` instead of
    compiling (nothing is half-done: it is raised before the compile starts)."""
    with _mode("cached"):
        yield


@contextlib.contextmanager
def waiting_notice(notice: Callable[[float, str], None]) -> Iterator[None]:
    """Within the block, ``notice(seconds, holder_pid)`` is called while this process waits
    for another one's compile (about every 0.1 s)."""
    gate = _gate()
    gate.waiters.append(notice)
    try:
        yield
    finally:
        gate.waiters.remove(notice)


def load_or_compile(build: Callable[[], T]) -> T:
    """``build()``, a call that compiles or loads kernels and can be repeated (no other
    effect), such as ``cem_core.runner.compile_case``. If it would compile while another
    process compiles, it waits for that process instead, then repeats ``build`` holding the
    lock: what the other process saved loads from the cache, the rest compiles here."""
    try:
        with _mode("retry"):
            return build()
    except _Busy:
        pass
    with hold():
        return build()
