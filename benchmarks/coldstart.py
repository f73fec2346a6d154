"""A new user's first run: ``python benchmarks/coldstart.py [--no-write] [--repeat N]``.

Each measurement is a fresh ``cem run EXAMPLE`` process with an empty NUMBA_CACHE_DIR (a
cold start: everything the scene uses is compiled), then the same command again with the
cache it filled (a warm start). For each: the wall time of the process, its peak resident
memory (the child's own rusage, ``os.wait4``) and what ``cem`` says it spent compiling. The
table is printed and written to the ``coldstart`` section of ``benchmarks/RESULTS.md``
(unless --no-write). Targets (issue 27): rebound <= 15 s and <= 400 MB cold, uniaxial-type1
<= 60 s cold. No number here is asserted: this is a benchmark, not a test.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import machine, machine_line, table, write_section

CEM = str(Path(sys.executable).with_name("cem"))
CASES = ("rebound", "uniaxial-type1")
TARGETS = {"rebound": "<= 15 s, <= 400 MB", "uniaxial-type1": "<= 60 s"}


def measure(example: str, cache: Path, out: Path) -> tuple[float, float, float | None]:
    """(wall [s], peak RSS [MB], compiling [s] as cem reports it, None if nothing compiled)
    of one ``cem run example`` with NUMBA_CACHE_DIR = cache."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    started = time.perf_counter()
    proc = subprocess.Popen(
        [CEM, "run", example, "-o", str(out), "-q"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stderr is not None
    err = proc.stderr.read()
    _, code, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - started
    proc.returncode = os.waitstatus_to_exitcode(code)
    if proc.returncode != 0:
        raise SystemExit(f"cem run {example} failed ({proc.returncode}):\n{err}")
    found = re.search(r"compiled \d+ kernels? in ([0-9.]+) s", err)
    return wall, usage.ru_maxrss / 1024.0, float(found.group(1)) if found else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--no-write", action="store_true", help="print only; leave RESULTS.md")
    ap.add_argument("--repeat", type=int, default=1, help="cold starts per case (best kept)")
    args = ap.parse_args()
    m = machine()
    rows = []
    for example in CASES:
        cold: list[tuple[float, float, float | None]] = []
        warm: tuple[float, float, float | None] | None = None
        for _ in range(args.repeat):
            tmp = Path(tempfile.mkdtemp(prefix="cem-cold-"))
            try:
                cold.append(measure(example, tmp / "cache", tmp / "a.h5"))
                warm = measure(example, tmp / "cache", tmp / "b.h5")
            finally:
                shutil.rmtree(tmp)
        best = min(cold)
        assert warm is not None
        for start, (wall, rss, compiling) in (("cold", best), ("warm", warm)):
            rows.append(
                [
                    f"`cem run {example}`",
                    start,
                    f"{wall:.1f}",
                    f"{rss:.0f}",
                    "-" if compiling is None else f"{compiling:.1f}",
                    TARGETS[example] if start == "cold" else "",
                ]
            )
            print(rows[-1], flush=True)
    body = "\n".join(
        [
            "## Cold start (`benchmarks/coldstart.py`)",
            "",
            f"Command: `python benchmarks/coldstart.py --repeat {args.repeat}`.",
            machine_line(m),
            "",
            "A fresh `cem run` process per row; cold: an empty NUMBA_CACHE_DIR, warm: the "
            "cache the cold run filled. Peak memory is the process's own maximum resident set "
            "size; compiling is what `cem run` reports (from Numba's compile events).",
            "",
            table(
                ["command", "start", "wall [s]", "peak memory [MB]", "compiling [s]", "target"],
                rows,
            ),
        ]
    )
    print(body)
    if not args.no_write:
        write_section("coldstart", body)


if __name__ == "__main__":
    main()
