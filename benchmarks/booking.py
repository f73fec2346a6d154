"""What the energy booking costs the step: ``python benchmarks/booking.py [--n N] [--rounds R]
[--no-write]``.

Serial ``Simulation.advance`` on the settled heap of ``benchmarks/throughput.py`` (N = 1e4 by
default; Table 1 constants, zeta = 1, exact integration), from the same saved state, with the
energy booking (``output.energy`` on, the default) and without it (off: the step is compiled
without ``WITH_ENERGY``), cohesionless and bonded (c = 1e5). The runs alternate, R rounds of
each, so a slow spell of this shared machine hits both; every figure is the best of its
rounds. The table is printed and written to the ``booking`` section of
``benchmarks/RESULTS.md`` (unless --no-write). No number here is asserted.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import COHESION, machine, machine_line, settled_state, table, write_section
from throughput import measure, settle_steps, steps_for


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=10_000, help="discs in the heap (10000)")
    ap.add_argument("--rounds", type=int, default=5, help="runs of each figure (5)")
    ap.add_argument("--no-write", action="store_true", help="print only; leave RESULTS.md")
    a = ap.parse_args(argv)
    m = machine()
    state = settled_state(a.n, settle_steps(False))
    steps = steps_for(a.n, False)
    best: dict[tuple[float, bool], float] = {}
    for _ in range(a.rounds):
        for c in (0.0, COHESION):
            for book in (False, True):
                r = measure(
                    state, cohesion=c, n_sample=0, threads=1, steps=steps, reps=1, book_energy=book
                )
                best[c, book] = min(best.get((c, book), float("inf")), r["s_per_step"])
                ms = r["s_per_step"] * 1e3
                print(f"c = {c:g}, booked {book}: {ms:.3f} ms a step", flush=True)
    rows = [
        [
            "bonded (c = 1e5)" if c else "cohesionless",
            f"{best[c, False] * 1e3:.3f}",
            f"{best[c, True] * 1e3:.3f}",
            f"{100.0 * (best[c, True] / best[c, False] - 1.0):+.1f} %",
        ]
        for c in (0.0, COHESION)
    ]
    flags = "" if a.n == 10_000 else f" --n {a.n}"
    text = "\n".join(
        [
            "## The energy booking's cost (`benchmarks/booking.py`)",
            "",
            f"Command: `python benchmarks/booking.py{flags} --rounds {a.rounds}`.",
            machine_line(m),
            "",
            f"Serial, N = {a.n:,}, {steps} steps a run, best of {a.rounds} alternating runs.",
            "",
            table(["rows", "without the booking [ms a step]", "with it [ms a step]", "cost"], rows),
        ]
    )
    print(text)
    if not a.no_write:
        write_section("booking", text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
