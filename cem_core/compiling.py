"""Telling the user that a run is compiling: the first run of a scene's parts compiles their
kernels (seconds to a minute, docs/PERFORMANCE.md), every later run loads them from the
cache. Without a word the terminal would stay blank for that time, and as long again while
another process compiles into the same cache (cem_core.compile_lock).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from numba.core import event
from tqdm import tqdm

from cem_core.compile_lock import waiting_notice
from cem_core.jit import CACHE_DIR


def _kernel_name(data: dict[str, Any]) -> str:
    """A compiled kernel's name without the flags of its build (cem_core.jit.specialize)."""
    return str(data["dispatcher"].py_func.__qualname__).split("__")[0].strip("_")


class CompileNotice(event.Listener):
    """Announces the first compile of a run, shows one bar tick per kernel compiled (with the
    kernel's name and the time so far) and reports the total when the run is done."""

    def __init__(self, write: Callable[[str], None], bar: bool) -> None:
        self.write = write
        self.show_bar = bar
        self.depth = 0
        self.kernels = 0
        self.seconds = 0.0  # spent compiling, summed over the top-level compiles
        self.started: float | None = None
        self.bar: tqdm | None = None

    def on_start(self, ev: event.Event) -> None:
        self.depth += 1
        if self.depth > 1:
            return
        first = self.started is None
        self.started = time.perf_counter()
        if first:
            self.write(
                "compiling the kernels this scene uses (its first run; later runs load them "
                f"from {CACHE_DIR})"
            )
            if self.show_bar:
                self.bar = tqdm(
                    unit="kernel", file=sys.stderr, desc="compiling", leave=False, disable=None
                )
        if self.bar is not None:
            self.bar.set_postfix_str(_kernel_name(ev.data), refresh=True)

    def on_end(self, ev: event.Event) -> None:
        if self.depth == 0:  # a compile refused at its start (cem_core.compile_lock)
            return
        self.depth -= 1
        if self.depth == 0 and self.started is not None:
            self.seconds += time.perf_counter() - self.started
            self.kernels += 1
            if self.bar is not None:
                self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        if self.started is not None:
            noun = "kernel" if self.kernels == 1 else "kernels"
            self.write(f"compiled {self.kernels} {noun} in {self.seconds:.1f} s (cached now)")


@contextmanager
def compile_notice(write: Callable[[str], None], bar: bool = True) -> Iterator[CompileNotice]:
    """Within the block, compiling kernels is announced through ``write`` (with a tqdm bar
    on stderr when ``bar`` and stderr is a terminal)."""
    notice = CompileNotice(write, bar)
    told: list[str] = []

    def waiting(seconds: float, holder: str) -> None:
        if not told:
            told.append(holder)
            who = f"process {holder}" if holder else "another process"
            write(f"waiting for {who}, which is compiling kernels into {CACHE_DIR}")

    event.register("numba:compile", notice)
    try:
        with waiting_notice(waiting):
            yield notice
    finally:
        event.unregister("numba:compile", notice)
        notice.close()


class CompileCount(event.Listener):
    """Counts the kernels compiled (callees included) and the seconds since the first began;
    ``on_change`` gets the count each time a kernel starts or ends compiling."""

    def __init__(self, on_change: Callable[[int], None] | None = None) -> None:
        self.on_change = on_change
        self.kernels = 0
        self.depth = 0
        self.started: float | None = None

    def on_start(self, ev: event.Event) -> None:
        self.depth += 1
        if self.started is None:
            self.started = time.perf_counter()
        if self.on_change is not None:
            self.on_change(self.kernels)

    def on_end(self, ev: event.Event) -> None:
        if self.depth > 0:  # else a compile refused at its start (cem_core.compile_lock)
            self.depth -= 1
            self.kernels += 1
            if self.on_change is not None:
                self.on_change(self.kernels)

    @property
    def seconds(self) -> float:
        return 0.0 if self.started is None else time.perf_counter() - self.started


@contextmanager
def compile_count(on_change: Callable[[int], None] | None = None) -> Iterator[CompileCount]:
    """Within the block, the kernels compiled are counted (:class:`CompileCount`)."""
    count = CompileCount(on_change)
    event.register("numba:compile", count)
    try:
        yield count
    finally:
        event.unregister("numba:compile", count)
