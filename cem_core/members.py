"""Running many full runs of one case (the members of a sweep, the rungs of a ladder) in
worker processes.

Each member is the case document with its own ``--set`` overrides and its own result file.
A member that fails (a NumericalError, an invalid dt, anything else) is reported with its
cause and the others go on. Workers are started with ``spawn``: a fresh interpreter, which
loads the compiled kernels from the disk cache, and no numba threading state inherited from
the parent.

Cost of a member: the CPU seconds (``time.process_time``) of its run after its step build is
loaded (so the first member of a worker is not charged for loading kernels), its wall
seconds, and element-steps (elements x steps).
"""

from __future__ import annotations

import multiprocessing
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from cem_core.errors import CaseError, NumericalError
from cem_core.loader import load_case
from cem_core.quantities import measure
from cem_core.runner import compile_case, run

__all__ = ["Member", "Outcome", "run_member", "run_members"]


@dataclass(frozen=True)
class Member:
    """One run to make: the case document, its overrides and the file it writes."""

    index: int
    doc: dict[str, Any]
    overrides: list[str]
    out: str
    quantities: list[str] = field(default_factory=list)


@dataclass
class Outcome:
    """What one member's run gave. ``status`` is the run's (complete, failed, cancelled) or
    "invalid" (refused before it started, e.g. dt above critical_dt); ``cause`` says why it
    did not complete."""

    index: int
    status: str
    cause: str
    out: str
    cpu_s: float = 0.0
    wall_s: float = 0.0
    element_steps: int = 0
    summary: dict[str, Any] | None = None
    values: dict[str, float | None] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def run_member(member: Member) -> Outcome:
    """Run one member here (in this process) and measure its quantities."""
    try:
        case = load_case(member.doc, overrides=member.overrides)
        compile_case(case)
    except CaseError as exc:
        return Outcome(member.index, "invalid", str(exc), member.out)
    cpu0, wall0 = time.process_time(), time.perf_counter()
    status, cause, summary = "complete", "", None
    try:
        summary = run(case, member.out)
        status = summary.status
    except CaseError as exc:  # dt above the stable limit, found when the scene is built
        status, cause = "invalid", str(exc)
    except NumericalError as exc:
        status, cause = "failed", f"{type(exc).__name__}: {exc}"
    except Exception as exc:  # a member's own failure must not stop the others
        status, cause = "failed", f"{type(exc).__name__}: {exc}"
    outcome = Outcome(
        member.index,
        status,
        cause,
        member.out,
        cpu_s=time.process_time() - cpu0,
        wall_s=time.perf_counter() - wall0,
    )
    if summary is not None:
        outcome.summary = summary.to_dict()
        outcome.element_steps = summary.n_elements * summary.steps
    if Path(member.out).exists() and member.quantities:
        values = measure(member.out, member.quantities)
        # a failed run's partial file is no measurement of the quantity
        outcome.values = values if status == "complete" else dict.fromkeys(values)
    else:
        outcome.values = dict.fromkeys(member.quantities)
    return outcome


def _crashed(member: Member, exc: BaseException) -> Outcome:
    outcome = Outcome(member.index, "failed", f"the worker process died: {exc}", member.out)
    outcome.values = dict.fromkeys(member.quantities)
    return outcome


def run_members(
    members: Sequence[Member], jobs: int, done: Callable[[Outcome], None] | None = None
) -> list[Outcome]:
    """Run every member, ``jobs`` at a time in worker processes (jobs = 1: one after another
    in this process); ``done`` is called as each finishes. Outcomes in member order."""
    outcomes: dict[int, Outcome] = {}

    def finish(o: Outcome) -> None:
        outcomes[o.index] = o
        if done is not None:
            done(o)

    if jobs <= 1 or len(members) <= 1:
        for m in members:
            finish(run_member(m))
    else:
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=min(jobs, len(members)), mp_context=context) as pool:
            futures: dict[Future[Outcome], Member] = {
                pool.submit(run_member, m): m for m in members
            }
            for future in as_completed(futures):
                m = futures[future]
                try:
                    finish(future.result())
                except BrokenProcessPool as exc:
                    finish(_crashed(m, exc))
    return [outcomes[m.index] for m in members]
