"""The price list behind the service's quota (``cem_core.timestep.estimate_cost``): what an
integration point, a wall and an output sample cost, in exact element-steps (issue 28).

``python benchmarks/cost_model.py [--quick] [--reps N] [--write]``

The unit is the CPU time of one element-step with exact integration on a settled bonded heap
of 1000 discs (``benchmarks/common.py``: three walls, about two contacts per disc), serial.
Every figure is CPU time (``time.process_time``), one thread, kernels warm, the best of
``--reps`` repetitions (the machine may be shared: the least disturbed one):

1. **Integration points**: the heap stepped from its settled state with exact integration
   and with N sampled cells, N = 16 ... 4096. Per step, sampled costs base + slope N: the
   slope from the two largest N, the base the largest t(N) - slope N over the grid (so the
   line is at or above every measured point). Both are per element-step of the heap.
2. **Steps and walls**: ``Simulation.advance`` of the rebound example (one disc, one wall)
   with 512 more lines far from it: the step's own cost, and per wall per step; the
   candidate search of a rebuild (``wall_candidates``), per element-wall pair, on the heap's
   discs against 64 lines.
3. **Setup and samples**: ``cem_core.run`` of the rebound with 1 and with 65 walls, one
   sample per run and ``output.every = 1``: per wall per run (its series in the file), per
   sample (the chunk between samples, the walls' series, energy, contact counts, the XDMF
   frame), and per wall per sample.
4. **Elements per sample and per check**: ``cem_core.run`` of a free chain of 1000 bonded
   discs with frames, every = 1 against one sample, per element per sample (less the
   sample's own cost); and ``guards.check_every = 1`` against none, per element per check.

A ``cem_core.run`` per-step figure is the difference of runs of two lengths, so that the
setup cancels. The table goes to the cost-model section of ``benchmarks/RESULTS.md`` with
``--write``; ``cem_core/timestep.py`` holds the prices, rounded up.
"""

from __future__ import annotations

import argparse
import copy
import os
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
from common import (
    fmt,
    machine,
    machine_line,
    settled_state,
    sim_from_state,
    source_state,
    write_section,
)
from common import table as md_table

from cem_core import example_case, load_case, run
from cem_core import timestep as ts
from cem_core.dynamics.books import T_COUNT
from cem_core.dynamics.tables import wall_candidates
from cem_core.runner import build_simulation
from cem_core.scene import build_scene

HEAP = 1000
SETTLE = 300
POINTS = (16, 64, 256, 1024, 4096)
MANY = 512  # far walls for the per-step figure
SOME = 64  # far walls for the per-run and per-sample figures
NEVER = 10**9  # steps: a sample or a check only at the ends


def best(reps: int, fn: Callable[[], float]) -> float:
    return min(fn() for _ in range(reps))


def heap_step(state: dict[str, Any], n_sample: int, steps: int) -> tuple[float, float]:
    """(CPU per step [s], contacts per step) of the heap from its settled state."""
    sim = sim_from_state(state, n_sample=n_sample)
    sim.advance(1)  # loads the build; the histories move on by one step
    contacts = float(sim.tally[T_COUNT])
    c0 = time.process_time()
    bad = sim.advance(steps)
    cpu = time.process_time() - c0
    if bad:
        raise RuntimeError(f"the heap failed with status {bad} (n_sample {n_sample})")
    return cpu / steps, 0.5 * (contacts + float(sim.tally[T_COUNT]))


def rebound(walls: int, every: int = NEVER) -> dict[str, Any]:
    """The rebound example with ``walls - 1`` more lines, parallel, 10 cm and more below."""
    case = example_case("rebound")
    case["output"] = {"every": every}
    case["guards"] = {"check_every": NEVER}
    base = case["walls"][0]
    case["walls"] += [
        {**base, "name": f"far{k}", "point": [0.0, -10.0 - k]} for k in range(walls - 1)
    ]
    return case


def chain(n: int, every: int = NEVER, check_every: int = NEVER) -> dict[str, Any]:
    case = example_case("rebound")
    case["contacts"].pop("element_wall", None)
    case.update(
        elements={"generator": "chain", "n": n, "radius": 0.08, "overlap": 0.002},
        walls=[],
        output={"every": every},
        guards={"check_every": check_every},
    )
    return case


def advance_step(case: dict[str, Any], steps: int) -> float:
    """CPU per step [s] of ``Simulation.advance`` of ``case`` (no output)."""
    c = load_case(case)
    sim = build_simulation(c, build_scene(c), c.dt)
    sim.advance(10)
    c0 = time.process_time()
    sim.advance(steps)
    return (time.process_time() - c0) / steps


def run_cpu(case: dict[str, Any], steps: int, tmp: Path) -> float:
    """CPU [s] of ``cem_core.run`` of ``case`` for ``steps`` steps (setup, steps, output)."""
    c = copy.deepcopy(case)
    c["duration"] = steps * c["dt"]
    c0 = time.process_time()
    run(load_case(c), tmp / "out.h5")
    return time.process_time() - c0


def per_step(case: dict[str, Any], steps: int, tmp: Path, reps: int) -> float:
    """CPU per step [s] of ``cem_core.run`` of ``case``: runs of 2 x ``steps`` less ``steps``."""
    run_cpu(case, steps, tmp)  # warm: builds and caches
    long = best(reps, lambda: run_cpu(case, 2 * steps, tmp))
    return (long - best(reps, lambda: run_cpu(case, steps, tmp))) / steps


def measure(quick: bool, reps: int) -> dict[str, Any]:
    m: dict[str, Any] = {}
    state = settled_state(HEAP, SETTLE)
    steps = 100 if quick else 400
    exact, contacts = [], []
    sampled: dict[int, list[float]] = {n: [] for n in POINTS}
    for _ in range(reps):
        t, c = heap_step(state, 0, steps)
        exact.append(t)
        contacts.append(c)
        for n in POINTS:
            sampled[n].append(heap_step(state, n, max(10, steps * 16 // n))[0])
    u = min(exact) / HEAP
    t_n = {n: min(v) for n, v in sampled.items()}
    large = [n for n in POINTS if n >= 256]
    slope = float(np.polyfit(large, [t_n[n] for n in large], 1)[0])
    base = max(t - slope * n for n, t in t_n.items())
    m.update(
        unit=u,
        exact_step=min(exact),
        contacts=float(np.median(contacts)),
        sampled_steps=t_n,
        sampled_base=base / HEAP,
        sampled_point=slope / HEAP,
    )

    n_adv = 5000 if quick else 20000
    one = best(reps, lambda: advance_step(rebound(1), n_adv))
    many = best(reps, lambda: advance_step(rebound(1 + MANY), n_adv))
    m.update(step=one, wall_step=(many - one) / MANY)

    sim = sim_from_state(state)
    a = np.zeros((SOME, 2))
    a[:, 1] = -10.0 - np.arange(SOME)
    args = (
        sim.x,
        sim.radius,
        a,
        np.tile([0.0, 1.0], (SOME, 1)),
        np.tile([1.0, 0.0], (SOME, 1)),
        np.full(SOME, np.inf),
        np.ones(SOME, np.int64),
        sim.skin,
    )
    wall_candidates(*args)

    def search() -> float:
        c0 = time.process_time()
        for _ in range(20):
            wall_candidates(*args)
        return (time.process_time() - c0) / (20 * HEAP * SOME)

    m["check"] = best(reps, search)

    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        s = 500 if quick else 2000
        run_cpu(rebound(1 + SOME), s, tmp)
        setup = best(reps, lambda: run_cpu(rebound(1 + SOME), s, tmp)) - best(
            reps, lambda: run_cpu(rebound(1), s, tmp)
        )
        sample1 = per_step(rebound(1, 1), s, tmp, reps) - per_step(rebound(1), s, tmp, reps)
        sample_some = per_step(rebound(1 + SOME, 1), s, tmp, reps) - per_step(
            rebound(1 + SOME), s, tmp, reps
        )
        k = s // 8
        f0 = per_step(chain(HEAP), k, tmp, reps)
        f1 = per_step(chain(HEAP, every=1), k, tmp, reps)
        g1 = per_step(chain(HEAP, check_every=1), k, tmp, reps)
    m.update(
        wall_setup=setup / SOME,
        sample=sample1,
        wall_sample=(sample_some - sample1) / SOME,
        element_sample=(f1 - f0 - sample1) / HEAP,
        element_check=(g1 - f0) / HEAP,
        chain_step=f0,
        chain_sample_step=f1,
        chain_check_step=g1,
    )
    return m


def report(m: dict[str, Any], cmd: str, wall_s: float, mach: dict[str, str], load_end: str) -> str:
    """The table: each figure in ns and in exact element-steps, next to its price in
    ``cem_core.timestep`` (sampled figures scaled from the heap's contacts to three rows)."""
    u = m["unit"]
    rows_scale = 3.0 * HEAP / m["contacts"]
    sampled = ", ".join(f"{n}: {fmt(t * 1e3)}" for n, t in m["sampled_steps"].items())
    spec = [
        (
            "exact element-step (the unit)",
            u,
            1.0,
            1.0,
            f"heap of {HEAP}: {fmt(m['exact_step'] * 1e3)} ms per step, "
            f"{fmt(m['contacts'])} contacts",
        ),
        (
            "sampled element-step, base",
            m["sampled_base"],
            rows_scale,
            ts.PRICE_SAMPLED_BASE,
            f"heap, ms per step at N = {sampled}",
        ),
        (
            "sampled element-step, per point",
            m["sampled_point"],
            rows_scale,
            ts.PRICE_SAMPLED_POINT,
            "heap, slope over N >= 256",
        ),
        ("step (one disc, one wall)", m["step"], 1.0, ts.PRICE_STEP, "rebound, Simulation.advance"),
        (
            "wall, per step",
            m["wall_step"],
            1.0,
            ts.PRICE_WALL_STEP,
            f"rebound, 1 vs {1 + MANY} walls, advance",
        ),
        (
            "element-wall candidate check",
            m["check"],
            1.0,
            ts.PRICE_WALL_CHECK,
            f"wall_candidates, {HEAP} discs x {SOME} lines",
        ),
        (
            "wall, per run",
            m["wall_setup"],
            1.0,
            ts.PRICE_WALL_RUN,
            f"rebound run, 1 vs {1 + SOME} walls",
        ),
        ("sample", m["sample"], 1.0, ts.PRICE_SAMPLE, "rebound run, every = 1 vs one sample"),
        (
            "wall, per sample",
            m["wall_sample"],
            1.0,
            ts.PRICE_WALL_SAMPLE,
            f"rebound run, 1 vs {1 + SOME} walls, every = 1",
        ),
        (
            "element, per sample (frames on)",
            m["element_sample"],
            1.0,
            ts.PRICE_ELEMENT_SAMPLE,
            f"chain of {HEAP}: {fmt(m['chain_step'] * 1e6)} / "
            f"{fmt(m['chain_sample_step'] * 1e6)} µs per step, one sample / every = 1",
        ),
        (
            "element, per stability check",
            m["element_check"],
            1.0,
            ts.PRICE_ELEMENT_CHECK,
            f"chain of {HEAP}: {fmt(m['chain_check_step'] * 1e6)} µs per step, check_every = 1",
        ),
    ]
    rows = [
        [what, fmt(cpu * 1e9), fmt(cpu / u), fmt(cpu / u * scale), fmt(price), on]
        for what, cpu, scale, price, on in spec
    ]
    header = ["what", "CPU [ns]", "exact element-steps", "to price", "price", "measured on"]
    return "\n".join(
        [
            "## Cost model (the quota's price list)",
            "",
            f"This run: `{cmd}`, {wall_s:.0f} s wall. {machine_line(mach)} Load average at "
            f"the end {load_end} (shared machine: the ratios are steadier than the absolute "
            f"figures). Core: {source_state()}.",
            "",
            md_table(header, rows),
            "",
            "'to price' is the figure in exact element-steps that `cem_core/timestep.py` must "
            "cover, and 'price' what it charges: the sampled rows scaled from the heap's "
            f"{fmt(m['contacts'] / HEAP)} contacts per disc to three (the contact graph of discs "
            "in the plane is planar, at most 3n edges).",
        ]
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--write", action="store_true", help="update benchmarks/RESULTS.md")
    args = ap.parse_args()
    t0 = time.perf_counter()
    mach = machine()
    m = measure(args.quick, args.reps)
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    cmd = "python benchmarks/cost_model.py" + (" --quick" if args.quick else "")
    text = report(m, cmd, time.perf_counter() - t0, mach, load)
    print(text)
    if args.write:
        write_section("cost-model", text)


if __name__ == "__main__":
    main()
