"""Compiling ahead of a first run: the step builds that the examples' stages use, for
``cem warmup`` and the service's workers. A run compiles only what its scene uses
(cem_core.jit.specialize), so there is no fixed set of kernels to warm: the examples stand
for the cases users start from, and any other case can be warmed by name or file.

Compiles wait for one another across processes (cem_core.compile_lock): a build that
another process is compiling is loaded once that process has saved it, not compiled twice.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from cem_core.compile_lock import CacheMiss, cached_only, load_or_compile
from cem_core.examples import example_case, list_examples
from cem_core.loader import load_case
from cem_core.runner import compile_case


def warmup_cases(threads: int = 1) -> list[dict[str, Any]]:
    """Every example as it is, and with ``threads`` > 1 each also at that many threads."""
    cases = []
    for name in list_examples():
        for n_threads in sorted({1, threads}):
            case = example_case(name)
            if n_threads > 1:
                case["threads"] = n_threads
            cases.append(case)
    return cases


def warmup(
    threads: int = 1,
    cases: list[Any] | None = None,
    report: Callable[[str, float], None] | None = None,
    *,
    only_cached: bool = False,
    stop: Callable[[], bool] | None = None,
) -> int:
    """Compile (or load) the step builds of ``cases`` (default :func:`warmup_cases`);
    ``report`` gets each case's name and the seconds it took. ``only_cached``: load what the
    cache holds and skip the rest, never compile; ``stop`` is asked before each case and
    ends the warm-up when it answers True. Returns how many distinct builds were loaded."""
    builds = set()
    for case in warmup_cases(threads) if cases is None else cases:
        if stop is not None and stop():
            break
        started = time.perf_counter()
        try:
            if only_cached:
                with cached_only():
                    parts = compile_case(case)
            else:
                parts = load_or_compile(lambda case=case: compile_case(case))
        except CacheMiss:
            continue
        builds.add(tuple(sorted(parts.items())))
        if report is not None:
            report(load_case(case).name, time.perf_counter() - started)
    return len(builds)
