"""Telling the user that a run is compiling: the first run of a scene's parts compiles their
kernels (seconds to a minute, docs/PERFORMANCE.md), every later run loads them from the
cache. Without a word the terminal would stay blank for that time.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from numba.core import event
from tqdm import tqdm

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
    event.register("numba:compile", notice)
    try:
        yield notice
    finally:
        event.unregister("numba:compile", notice)
        notice.close()
