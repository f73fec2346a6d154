"""Where a cold start's compiling goes: ``python benchmarks/compile_profile.py [EXAMPLE ...]``.

Each example (default: rebound, uniaxial-type1) runs as ``cem run EXAMPLE`` in a fresh
interpreter with an empty NUMBA_CACHE_DIR (a temporary directory), which listens to Numba's
``numba:compile`` events: every kernel compiled, nested inside the kernel whose typing asked
for it. Each compile is timed in CPU seconds of the process (``time.process_time``, so a
busy machine stretches wall time more than these), callees included. The table has one row
per call path (kernel inside kernel) whose compile took at least --min seconds, indented by
depth, and its ``self`` column is the time not spent in a nested compile (an inlined helper
is typed and lowered inside its caller, so its time is its caller's self time). A second
table splits the same CPU seconds by phase: Numba's passes by name (``numba:run_pass``
events, each without the passes nested in it) and LLVM's work inside the lowering, timed
around Numba's code library (parsing the IR text, the function passes, the module passes
after linking the callees, machine code). The tables are printed and written to the
``compile-profile`` section of ``benchmarks/RESULTS.md`` (unless --no-write). No number
here is asserted: this is a benchmark, not a test.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

EXAMPLES = ("rebound", "uniaxial-type1")
HEADER = ["kernel (nested: compiled inside the one above)", "CPU [s]", "self [s]", "compiles"]
PHASE_HEADER = ["phase", "CPU [s]"]
LLVM_PHASES = {  # Numba's code-library methods that run LLVM, by what they do
    "add_ir_module": "LLVM: IR text parsed",  # with the next entry, which runs inside it
    "_optimize_functions": "LLVM: function passes (at NUMBA_OPT)",
    "_optimize_final_module": "LLVM: module passes, callees linked in",
    "_finalize_specific": "LLVM: machine code",
}


def _time_phases(phases: dict[str, float]) -> None:
    """Add each pass's CPU seconds (without the passes nested in it) and each LLVM phase's
    to ``phases``, by name."""
    from numba.core import codegen, event

    class Passes(event.Listener):
        def __init__(self) -> None:
            self.stack: list[list[Any]] = []  # [name, start, nested seconds]

        def on_start(self, ev: event.Event) -> None:
            name = "Numba: " + ev.data["name"].split(" [")[0]
            self.stack.append([name, time.process_time(), 0.0])

        def on_end(self, ev: event.Event) -> None:
            name, start, nested = self.stack.pop()
            spent = time.process_time() - start
            phases[name] = phases.get(name, 0.0) + spent - nested
            if self.stack:
                self.stack[-1][2] += spent

    event.register("numba:run_pass", Passes())
    for name in LLVM_PHASES:
        cls = codegen.JITCodeLibrary if name == "_finalize_specific" else codegen.CPUCodeLibrary
        method = getattr(cls, name)

        def timed(self: Any, *args: Any, _method: Any = method, _name: str = name) -> Any:
            start = time.process_time()
            try:
                return _method(self, *args)
            finally:
                phases[_name] = phases.get(_name, 0.0) + time.process_time() - start

        setattr(cls, name, timed)


def _child(example: str, out: Path, report: Path) -> None:
    """Run ``cem run example`` in this process and write each compile's path and CPU seconds
    to ``report`` (JSON)."""
    from numba.core import event

    compiles: list[dict[str, Any]] = []

    class Timer(event.Listener):
        def __init__(self) -> None:
            self.stack: list[int] = []  # the open compiles, outermost first

        def on_start(self, ev: event.Event) -> None:
            fn = ev.data["dispatcher"].py_func
            # the part flags of a specialized build (cem_core.jit.specialize) follow "__"
            name = f"{fn.__module__.rsplit('.', 1)[-1]}.{fn.__qualname__.split('__')[0]}"
            path = [compiles[k]["path"][-1] for k in self.stack] + [name]
            self.stack.append(len(compiles))  # compiles in the order they start
            compiles.append({"path": path, "cpu": -time.process_time(), "self": 0.0})

        def on_end(self, ev: event.Event) -> None:
            if not self.stack:  # a compile refused at its start (cem_core.compile_lock)
                return
            c = compiles[self.stack.pop()]
            c["cpu"] += time.process_time()
            c["self"] += c["cpu"]
            if self.stack:
                compiles[self.stack[-1]]["self"] -= c["cpu"]

    event.register("numba:compile", Timer())
    phases: dict[str, float] = {}
    _time_phases(phases)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    from cem_core import cli

    sys.argv = ["cem", "run", example, "-o", str(out), "-q"]
    try:
        cli.main()
    except SystemExit as exc:
        if exc.code not in (0, None):
            raise
    report.write_text(
        json.dumps(
            {
                "compiles": compiles,
                "phases": phases,
                "wall": time.perf_counter() - wall0,
                "cpu": time.process_time() - cpu0,
            }
        )
    )


def profile(example: str) -> dict[str, Any]:
    """The compiles of one cold ``cem run example`` (a fresh interpreter and cache)."""
    with tempfile.TemporaryDirectory(prefix="cem-profile-") as tmp:
        report = Path(tmp) / "report.json"
        env = {**os.environ, "NUMBA_CACHE_DIR": str(Path(tmp) / "cache")}
        cmd = [sys.executable, __file__, "--child", example, str(Path(tmp) / "r.h5"), str(report)]
        subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL)
        return dict(json.loads(report.read_text()))


def tree_rows(compiles: list[dict[str, Any]], min_cpu: float) -> list[list[str]]:
    """One row per call path with at least ``min_cpu`` CPU seconds, in call order, each
    path's compiles summed (a kernel compiled for two signatures, or twice in a path)."""
    total: dict[tuple[str, ...], list[float]] = {}
    first: dict[tuple[str, ...], int] = {}
    for k, c in enumerate(compiles):
        path = tuple(c["path"])
        acc = total.setdefault(path, [0.0, 0.0, 0.0])
        acc[0] += c["cpu"]
        acc[1] += c["self"]
        acc[2] += 1
        first.setdefault(path, k)

    def order(path: tuple[str, ...]) -> tuple[int, ...]:
        # a tree: each path under its caller's, in the order the paths first began
        return tuple(first[path[: d + 1]] for d in range(len(path)))

    rows = []
    for path in sorted(total, key=order):
        cpu, own, n = total[path]
        if cpu < min_cpu:
            continue
        name = "&nbsp;" * 4 * (len(path) - 1) + f"`{path[-1]}`"
        rows.append([name, f"{cpu:.1f}", f"{own:.1f}", str(int(n))])
    return rows


def phase_rows(phases: dict[str, float], min_cpu: float) -> list[list[str]]:
    """The phases of at least ``min_cpu`` seconds, largest first. LLVM's phases run inside
    Numba's lowering, and the function passes inside the parsing: each is counted once."""
    t = {**dict.fromkeys(LLVM_PHASES, 0.0), **phases}
    t["add_ir_module"] -= t["_optimize_functions"]
    t["Numba: native_lowering"] = t.get("Numba: native_lowering", 0.0) - sum(
        t[name] for name in LLVM_PHASES
    )
    rows = sorted(((LLVM_PHASES.get(k, k), v) for k, v in t.items()), key=lambda r: -r[1])
    return [[name, f"{cpu:.1f}"] for name, cpu in rows if cpu >= min_cpu]


def main() -> None:
    if len(sys.argv) == 5 and sys.argv[1] == "--child":
        _child(sys.argv[2], Path(sys.argv[3]), Path(sys.argv[4]))
        return
    from common import machine, machine_line, source_state, table, write_section

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("examples", nargs="*", default=list(EXAMPLES), help="example case names")
    ap.add_argument("--min", type=float, default=0.5, help="leave out paths under this [s]")
    ap.add_argument("--no-write", action="store_true", help="print only; leave RESULTS.md")
    args = ap.parse_args()
    m = machine()
    parts = [
        "## Compile profile (`benchmarks/compile_profile.py`)",
        "",
        f"Command: `python benchmarks/compile_profile.py {' '.join(args.examples)}`.",
        machine_line(m),
        f"Code: {source_state()}.",
        "",
        "A cold `cem run` per example (a fresh interpreter, an empty NUMBA_CACHE_DIR). CPU "
        "seconds of the process (`time.process_time`) per compile, callees included; `self` "
        "leaves out the nested compiles (an inlined helper counts in its caller's self time); "
        f"call paths under {args.min} s left out. Below each, the same seconds by phase: "
        "Numba's passes (each without the passes nested in it; `native_lowering` without "
        f"LLVM's phases, which run inside it); phases under {args.min} s left out.",
    ]
    for example in args.examples:
        got = profile(example)
        compiled = sum(c["cpu"] for c in got["compiles"] if len(c["path"]) == 1)
        rows = tree_rows(got["compiles"], args.min)
        parts += [
            "",
            f"`cem run {example}`: {got['wall']:.1f} s wall and {got['cpu']:.1f} s CPU in the "
            f"process, {compiled:.1f} s of it compiling ({len(got['compiles'])} compiles).",
            "",
            table(HEADER, rows),
            "",
            table(PHASE_HEADER, phase_rows(got["phases"], args.min)),
        ]
        print("\n".join(parts[-6:]), flush=True)
    body = "\n".join(parts)
    if not args.no_write:
        write_section("compile-profile", body)


if __name__ == "__main__":
    main()
