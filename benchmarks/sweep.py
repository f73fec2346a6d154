"""A sweep in worker processes against the same members one after another:
``python benchmarks/sweep.py [--count N] [--members M] [--jobs J] [--rounds R] [--no-write]``.

The sweep is issue 30's use: a calibration of the ``uniaxial-type1`` example's specimen
(``--count`` discs, default 200 as in the example) over M = 8 element-element cohesions,
each member a full run (preparation, self-standing, compression to failure) with its own
result file, through :func:`cem_core.sweep.run_sweep`. Serial: ``jobs = 1``, every member in
this process, whose kernels are loaded before the clock starts. Parallel: ``jobs = J``
(default 2) spawned workers; their start, imports and kernel loading are inside the time.
The two alternate, R rounds of each (a slow spell of the shared machine hits both); the
figure is each round's parallel / serial wall time, and the target is <= 0.6 on 2 cores. The
load average is printed at the start and the end of each run, and the table goes to the
``sweep`` section of ``benchmarks/RESULTS.md`` (unless --no-write). No number here is
asserted.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import machine, machine_line, source_state, table, write_section

from cem_core.examples import uniaxial
from cem_core.runner import compile_case
from cem_core.sweep import plan, run_sweep

TARGET = 0.6


def loadavg() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


def timed(p: object, root: Path, jobs: int) -> tuple[float, str, str, int]:
    """(wall s, load before, load after, members complete) of one sweep into ``root``."""
    shutil.rmtree(root, ignore_errors=True)
    before = loadavg()
    t0 = time.perf_counter()
    result = run_sweep(p, root, jobs)  # type: ignore[arg-type]
    wall = time.perf_counter() - t0
    done = sum(r["status"] == "complete" for r in result["members"])
    return wall, before, loadavg(), done


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--count", type=int, default=200, help="discs in the specimen (200)")
    ap.add_argument("--members", type=int, default=8, help="cohesions swept (8)")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes (2)")
    ap.add_argument("--rounds", type=int, default=2, help="runs of each (2)")
    ap.add_argument("--no-write", action="store_true", help="print only; leave RESULTS.md")
    a = ap.parse_args(argv)
    m = machine()
    case = uniaxial(1, count=a.count)
    cohesions = [round(5e4 + k * 1e4) for k in range(a.members)]
    grid = "contacts.element_element.cohesion=" + ",".join(str(c) for c in cohesions)
    p = plan(case, [grid])
    compile_case(case)  # the serial sweep runs in this process: its kernels loaded first
    scratch = Path(tempfile.mkdtemp(prefix="cem-bench-sweep-"))
    rows, ratios = [], []
    try:
        for k in range(a.rounds):
            serial = timed(p, scratch / "serial", 1)
            parallel = timed(p, scratch / "parallel", a.jobs)
            ratio = parallel[0] / serial[0]
            ratios.append(ratio)
            for what, (wall, before, after, done) in (
                ("serial", serial),
                (f"{a.jobs} workers", parallel),
            ):
                rows.append([k + 1, what, f"{wall:.2f}", done, before, after])
            print(f"round {k + 1}: serial {serial[0]:.2f} s, {a.jobs} workers "
                  f"{parallel[0]:.2f} s, ratio {ratio:.3f}", flush=True)  # fmt: skip
        member_cpu = json.loads((scratch / "serial" / "sweep.json").read_text())["members"]
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    cpu = sorted(r["cpu_s"] for r in member_cpu)
    failed = "; ".join(
        f"member {r['member']} (c = {r['contacts.element_element.cohesion']:g}): {r['status']}, "
        f"{r['cause']}"
        for r in member_cpu
        if r["status"] != "complete"
    )
    flags = f" --count {a.count} --members {a.members} --jobs {a.jobs} --rounds {a.rounds}"
    text = "\n".join(
        [
            "## A sweep in worker processes (`benchmarks/sweep.py`, issue 30)",
            "",
            f"Command: `python benchmarks/sweep.py{flags}`. {source_state()}.",
            machine_line(m),
            "",
            f"`uniaxial-type1` with {a.count} discs, {a.members} members over "
            f"contacts.element_element.cohesion = {cohesions[0]:g} ... {cohesions[-1]:g}; "
            f"each member's CPU time in the serial sweep {cpu[0]:.2f}-{cpu[-1]:.2f} s. "
            "Serial: one after another in one process, kernels loaded before the clock; "
            f"{a.jobs} workers: spawned processes, their start and kernel loading included. "
            "Load average (1, 5, 15 min) at the start and the end of each sweep: the machine "
            "is shared with other work, which the figures include. Linux puts each login "
            "session's processes in one scheduler group (autogroup) and shares the CPU "
            "between groups: while other sessions keep both cores busy, the two workers "
            "together get the CPU time that one process would, and no sweep can run faster "
            "than serial; the target needs idle cores.",
            "",
            table(["round", "sweep", "wall [s]", "complete", "load at start", "load at end"], rows),
            "",
            f"parallel / serial: {', '.join(f'{r:.3f}' for r in ratios)} (target <= {TARGET}); "
            f"best {min(ratios):.3f}."
            + (f" Not complete (both sweeps): {failed}." if failed else ""),
        ]
    )
    print(text)
    if not a.no_write:
        write_section("sweep", text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
