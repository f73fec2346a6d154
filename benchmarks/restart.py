"""What the restart state costs a run: ``python benchmarks/restart.py [--n N ...] [--steps S]
[--no-write]``.

The uniaxial Type 3 specimen (``cem_core.examples.uniaxial``) of N discs, S steps of its
compaction (``output.every`` = 100): the whole run's wall time, the time it spent writing
``/checkpoint`` as it closed (the one write the restart adds: nothing is written while the
run goes on), the checkpoint's size against the file's, and the time a continued run takes
from its call to its first step (reading the checkpoint, rebuilding the scene, putting the
state in place). The table is printed and written to the ``restart``
section of ``benchmarks/RESULTS.md`` (unless --no-write). No number here is asserted.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import machine, machine_line, table, write_section

from cem_core import run
from cem_core.examples import uniaxial
from cem_core.io.h5md import H5MDWriter
from cem_core.io.results import Results

DT = 1.5e-5  # below the critical_dt of the larger specimens


class _Timed:
    """Wall time spent in H5MDWriter.write_state, and at the first progress call."""

    def __init__(self) -> None:
        self.write = 0.0
        self.first_step: float | None = None
        self._write_state = H5MDWriter.write_state

    def __enter__(self) -> _Timed:
        timed = self

        def write_state(writer: H5MDWriter, *args: Any) -> None:
            t0 = time.perf_counter()
            timed._write_state(writer, *args)
            timed.write += time.perf_counter() - t0

        H5MDWriter.write_state = write_state  # type: ignore[method-assign]
        return self

    def __exit__(self, *exc: object) -> None:
        H5MDWriter.write_state = self._write_state  # type: ignore[method-assign]

    def progress(self, step: int, total: int) -> None:
        if self.first_step is None:
            self.first_step = time.perf_counter()


def measure(n: int, steps: int, folder: Path) -> dict[str, float]:
    case = uniaxial(3, count=n)
    case["dt"] = DT
    case["duration"] = steps * DT
    case["output"] = {"every": 100}
    head = folder / f"head{n}.h5"
    with _Timed() as t:
        started = time.perf_counter()
        run(case, head, progress=t.progress)
        wall = time.perf_counter() - started
    with Results(head) as res:
        arrays, _ = res.checkpoint() or ({}, {})
        rows = len(arrays["pairs/a"]) + len(arrays["wall_rows/a"])
    state_bytes = sum(a.nbytes for a in arrays.values())
    longer = {**case, "duration": (steps + 100) * DT}
    with _Timed() as t2:
        started = time.perf_counter()
        run(longer, folder / f"rest{n}.h5", start_from=head, progress=t2.progress)
        resumed_start = (t2.first_step or started) - started
    return {
        "n": n,
        "rows": rows,
        "wall": wall,
        "write": t.write,
        "state_mb": state_bytes / 1e6,
        "file_mb": os.path.getsize(head) / 1e6,
        "resumed_start": resumed_start,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, nargs="+", default=[2000, 10000], help="discs (2000 10000)")
    ap.add_argument("--steps", type=int, default=1000, help="steps of each run (1000)")
    ap.add_argument("--no-write", action="store_true", help="print only; leave RESULTS.md")
    a = ap.parse_args(argv)
    m = machine()
    with tempfile.TemporaryDirectory() as tmp:
        results = [measure(n, a.steps, Path(tmp)) for n in a.n]
    rows = [
        [
            f"{r['n']:,}",
            f"{r['rows']:,}",
            f"{r['wall']:.2f}",
            f"{r['write'] * 1e3:.1f}",
            f"{100.0 * r['write'] / r['wall']:.2f} %",
            f"{r['state_mb']:.2f}",
            f"{r['file_mb']:.2f}",
            f"{r['resumed_start']:.2f}",
        ]
        for r in results
    ]
    head = [
        "N",
        "contact rows",
        "run [s]",
        "checkpoint write [ms]",
        "share of the run",
        "checkpoint [MB]",
        "file [MB]",
        "continued run to its first step [s]",
    ]
    text = "\n".join(
        [
            "## The restart state's cost (`benchmarks/restart.py`)",
            "",
            f"Command: `python benchmarks/restart.py --n {' '.join(map(str, a.n))} "
            f"--steps {a.steps}`.",
            machine_line(m),
            "",
            f"The uniaxial specimen with N discs, {a.steps} steps of its compaction, a sample "
            "every 100 steps. The checkpoint is written once, as the file closes; its size is "
            "uncompressed. The continued run (100 steps more) to its first step: reading and "
            "checking the checkpoint, building the scene from the case (the random packing "
            "drawn again), putting the state in place. The early compaction is a loose "
            "packing with few contact rows; a dense one holds about three per element, "
            "some 620 bytes each in the checkpoint. The machine was shared with other jobs "
            "(the load average above): the times are of a busy machine.",
            "",
            table(head, rows),
        ]
    )
    print(text)
    if not a.no_write:
        write_section("restart", text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
