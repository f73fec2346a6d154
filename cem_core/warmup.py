"""Compiling ahead of a first run: the step builds that the examples' stages use, for
``cem warmup`` and the service's workers. A run compiles only what its scene uses
(cem_core.jit.specialize), so there is no fixed set of kernels to warm: the examples stand
for the cases users start from, and any other case can be warmed by name or file.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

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
) -> int:
    """Compile (or load) the step builds of ``cases`` (default :func:`warmup_cases`);
    ``report`` gets each case's name and the seconds it took. Returns how many distinct
    builds the cases use."""
    builds = set()
    for case in warmup_cases(threads) if cases is None else cases:
        started = time.perf_counter()
        builds.add(tuple(sorted(compile_case(case).items())))
        if report is not None:
            report(load_case(case).name, time.perf_counter() - started)
    return len(builds)
