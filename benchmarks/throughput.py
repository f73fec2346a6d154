"""Throughput of the CEM step loop: ``python benchmarks/throughput.py [--quick] [--no-write]``.

Measures, on settled 2-D packings of N = 1e3, 1e4 and 1e5 discs (d uniform in 0.16-0.30 cm,
rho = 2.5, Table 1 constants kn = 1e7, ks = 0.25e7, zeta = 1, mu = 0; base and side walls;
gravity; built by :func:`common.packing` and settled for a few hundred steps):

1. particle-steps/s and contact-steps/s (active contacts = rows with b > 0) of
   ``Simulation.advance(n)``, cohesionless (c = 0) and bonded (c = 1e5), exact and sampled(16)
   integration, serial (``parallel=False``) and with 2 threads (``parallel=True``,
   ``numba.set_num_threads(2)``), with the threading layer actually used;
2. the fitted exponent of cost against N (log-log slope of seconds per step);
3. "model only what a scene requires": the same packing through ``cem_core.run`` as a full
   scene, without walls, with c = 0, with outputs off, and with everything absent against
   the bare ``Simulation.advance`` (the runner's own overhead);
4. where a step's time goes: the contact-row kernel alone, the scatter alone, the rest;
5. compile time: a cold start (empty NUMBA_CACHE_DIR) and a warm start, each in a fresh
   process.

Each table is printed and written to the throughput section of ``benchmarks/RESULTS.md``
(unless --no-write). Timings are wall-clock; every figure is the best of the repeats, as
the machine may be shared. No number here is asserted: this is a benchmark, not a test.

The peer benchmark's side of ours (the packing for LAMMPS, our figures on it) is
``benchmarks/peer.py``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numba
import numpy as np
from common import (
    COHESION,
    active_contacts,
    machine,
    machine_line,
    settled_state,
    sim_from_state,
    source_state,
    table,
    write_section,
)
from compile_time import compile_times
from model_only import model_only

import cem_core.jit
from cem_core.contact.layout import P_MU
from cem_core.dynamics.books import T_BONDED
from cem_core.dynamics.bundles import RowForces

SIZES = (1_000, 10_000, 100_000)
MODES = ((0, "exact"), (16, "sampled 16"))
FRICTION = 0.5
"""mu [-] of the breakdown's frictional rows: the heap's own constants otherwise."""


def _threads(k: int) -> None:
    numba.set_num_threads(min(k, numba.config.NUMBA_NUM_THREADS))


def _counts(sim: Any) -> tuple[int, int]:
    """Active (b > 0) pair and wall rows; a rebuild clears the result rows, so step on
    (at most a few steps) until a step ends without one."""
    for _ in range(5):
        r0 = sim.rebuilds
        if sim.advance(1):
            break
        if sim.rebuilds == r0:
            break
    return active_contacts(sim)


def settle_steps(quick: bool) -> int:
    """Steps that settle the packings before anything is timed."""
    return 100 if quick else 300


def steps_for(n: int, quick: bool) -> int:
    """Steps per timed run: short, so that the heap stays at its settled state (a frictionless,
    cohesionless heap keeps flowing at its rough top surface) and the same for every variant."""
    if quick:
        return min(200, max(10, int(4e5 / n)))
    return min(400, max(40, int(2e6 / n)))


def measure(
    state: dict,
    *,
    cohesion: float,
    n_sample: int,
    threads: int,
    steps: int,
    reps: int = 2,
    book_energy: bool = True,
) -> dict[str, Any]:
    """Best of ``reps`` timings of Simulation.advance(steps), each from the settled state
    (``book_energy``: with the energy booking, as output.energy on)."""
    _threads(threads)
    best = math.inf
    best_cpu = math.inf
    contacts = []
    rebuilds = 0
    bad = 0
    for _ in range(reps):
        sim = sim_from_state(
            state,
            cohesion=cohesion,
            n_sample=n_sample,
            parallel=threads > 1,
            book_energy=book_energy,
        )
        n = len(sim.radius)
        bad |= sim.advance(1)  # compiles when the cache is cold; histories move on one step
        c0 = sum(_counts(sim))
        r0 = sim.rebuilds
        t = time.perf_counter()
        cpu = time.process_time()
        bad |= sim.advance(steps)
        el = time.perf_counter() - t
        best_cpu = min(best_cpu, time.process_time() - cpu)
        rebuilds = sim.rebuilds - r0
        c1 = sum(_counts(sim))
        contacts.append(0.5 * (c0 + c1))
        best = min(best, el)
    if bad:
        raise RuntimeError(f"run failed with status {bad} (N={n}, c={cohesion}, n={n_sample})")
    per_step = best / steps
    ee, ew = _counts(sim)
    return {
        "n": n,
        "cohesion": cohesion,
        "n_sample": n_sample,
        "threads": threads,
        "steps": steps,
        "s_per_step": per_step,
        "cpu_per_step": best_cpu / steps,
        "particle_steps": n / per_step,
        "contact_steps": float(np.mean(contacts)) / per_step,
        "contacts_per_disc": ee / n,
        "wall_contacts": ew,
        "rebuilds": rebuilds,
        "bonded": int(sim.tally[T_BONDED]),
        "layer": cem_core.jit.threading_layer() if threads > 1 else "-",
    }


def serial_and_parallel(
    state: dict, *, cohesion: float, n_sample: int, steps: int, reps: int, book_energy: bool = True
) -> dict[int, dict[str, Any]]:
    """{threads: the best of ``reps`` runs} for 1 and 2 threads, the runs alternating, so
    that a slow spell of this shared machine hits both and the speedup stays fair."""
    best: dict[int, dict[str, Any]] = {}
    for _ in range(reps):
        for threads in (1, 2):
            r = measure(
                state,
                cohesion=cohesion,
                n_sample=n_sample,
                threads=threads,
                steps=steps,
                reps=1,
                book_energy=book_energy,
            )
            if threads not in best or r["s_per_step"] < best[threads]["s_per_step"]:
                best[threads] = r
    return best


# -- 1. throughput ---------------------------------------------------------------------------
def throughput(sizes: tuple[int, ...], settle: int, quick: bool) -> list[dict[str, Any]]:
    rows = []
    for n in sizes:
        _threads(2)
        t = time.perf_counter()
        state = settled_state(n, settle)
        print(f"# N={n}: packing + {settle}-step settle ready in {time.perf_counter() - t:.1f} s")
        for cohesion in (0.0, COHESION):
            for n_sample, _ in MODES:
                runs = serial_and_parallel(
                    state,
                    cohesion=cohesion,
                    n_sample=n_sample,
                    steps=steps_for(n, quick),
                    reps=2 if quick else 3,
                )
                for threads, r in runs.items():
                    r["settle"] = settle
                    rows.append(r)
                    print(
                        f"  c={cohesion:g} n_sample={n_sample} threads={threads}: "
                        f"{r['s_per_step'] * 1e3:.3f} ms/step, "
                        f"{r['particle_steps']:.3g} particle-steps/s, "
                        f"{r['contacts_per_disc']:.3f} contacts/disc"
                    )
    return rows


def throughput_table(rows: list[dict[str, Any]]) -> str:
    out = []
    for r in rows:
        mode = "exact" if r["n_sample"] == 0 else f"sampled {r['n_sample']}"
        two = [
            q
            for q in rows
            if q["n"] == r["n"]
            and q["cohesion"] == r["cohesion"]
            and q["n_sample"] == r["n_sample"]
            and q["threads"] == 2
        ]
        speed = ""
        if r["threads"] == 1 and two:
            speed = f"{r['s_per_step'] / two[0]['s_per_step']:.2f}"
        out.append(
            [
                f"{r['n']:,}",
                "bonded (c = 1e5)" if r["cohesion"] > 0 else "cohesionless",
                mode,
                r["threads"],
                r["layer"],
                f"{r['s_per_step'] * 1e3:.3g}",
                f"{r['cpu_per_step'] * 1e3:.3g}",
                f"{r['particle_steps']:.3g}",
                f"{r['contact_steps']:.3g}",
                f"{r['contacts_per_disc']:.3f} (+{r['wall_contacts']} wall)",
                r["steps"],
                r["rebuilds"],
                speed,
            ]
        )
    return table(
        [
            "N",
            "contacts",
            "integration",
            "threads",
            "layer",
            "ms/step",
            "CPU ms/step",
            "particle-steps/s",
            "contact-steps/s",
            "contacts/disc",
            "steps timed",
            "rebuilds",
            "2-thread speedup",
        ],
        out,
    )


# -- 2. scaling ------------------------------------------------------------------------------
def scaling(rows: list[dict[str, Any]]) -> list[list[Any]]:
    out = []
    for cohesion in (0.0, COHESION):
        for n_sample, mode in MODES:
            for threads in (1, 2):
                sel = sorted(
                    (r["n"], r["s_per_step"], r["contacts_per_disc"])
                    for r in rows
                    if r["cohesion"] == cohesion
                    and r["n_sample"] == n_sample
                    and r["threads"] == threads
                )
                if len(sel) < 2:
                    continue
                ln = np.log([s[0] for s in sel])
                lt = np.log([s[1] for s in sel])
                slope = float(np.polyfit(ln, lt, 1)[0])
                cpd = [s[2] for s in sel]
                out.append(
                    [
                        "bonded" if cohesion > 0 else "cohesionless",
                        mode,
                        threads,
                        ", ".join(f"{s[0]:.0e}".replace("e+0", "e") for s in sel),
                        f"{min(cpd):.3f}-{max(cpd):.3f}",
                        f"{slope:.3f}",
                        "yes" if abs(slope - 1.0) <= 0.1 else "no",
                    ]
                )
    return out


def numbering(n: int, settle: int, quick: bool) -> list[list[Any]]:
    """Serial exact step of the N packing numbered along the Z-order curve (as `cem run`
    numbers every case) against the same packing numbered in order of deposition."""
    out = []
    for cohesion in (0.0, COHESION):
        ms = {}
        for order in ("spatial", "deposited"):
            state = settled_state(n, settle, numbering=order)
            r = measure(
                state,
                cohesion=cohesion,
                n_sample=0,
                threads=1,
                steps=steps_for(n, quick),
                reps=2 if quick else 3,
            )
            ms[order] = r["s_per_step"]
            out.append(
                [
                    "bonded (c = 1e5)" if cohesion > 0 else "cohesionless",
                    "Z-order (cem run)" if order == "spatial" else "deposition",
                    f"{r['s_per_step'] * 1e3:.2f}",
                    f"{r['particle_steps']:.3g}",
                    f"{r['contacts_per_disc']:.3f}",
                    f"{ms[order] / ms['spatial']:.2f}",
                ]
            )
            print("  " + " | ".join(out[-1]))
    return out


# -- 4. where a step's time goes -------------------------------------------------------------
def aligned_copy(a: np.ndarray) -> np.ndarray:
    """A copy of a table array with its rows on cache lines, as the tables keep them."""
    from cem_core.dynamics.tables import rows_array

    out = rows_array(*a.shape, zero=False)
    out[:] = a
    return out


def breakdown(n: int, settle: int, reps: int = 5) -> list[list[Any]]:
    """Whole step against the contact-row kernel and the scatter alone (serial)."""
    from cem_core.dynamics import contacts, scatter

    state = settled_state(n, settle)
    out = []
    for label, cohesion, mu in (
        ("cohesionless", 0.0, 0.0),
        (f"frictional (mu = {FRICTION:g})", 0.0, FRICTION),
        ("bonded", COHESION, 0.0),
    ):
        for n_sample, mode in MODES:
            _threads(1)
            sim = sim_from_state(state, cohesion=cohesion, n_sample=n_sample)
            sim.pp[..., P_MU] = mu
            sim.pw[..., P_MU] = mu
            sim.advance(2)

            def best(f: Any, inner: int = 5) -> float:
                f()
                ts = []
                for _ in range(reps):
                    t = time.process_time()  # serial: CPU time is steadier on a shared machine
                    for _ in range(inner):
                        f()
                    ts.append((time.process_time() - t) / inner)
                return min(ts)

            step = best(lambda: sim.advance(1))  # noqa: B023
            p = sim.pairs
            hist, spill, res = (aligned_copy(a) for a in (p.hist, p.spill, p.res))
            bundles = sim.step_arguments()
            ee, consts, acc, ev_log = bundles[3], bundles[5], bundles[9], bundles[8]
            try:
                n_blocks = len(p.blocks[0]) - 1
                parts = contacts.block_parts(n_blocks)
                F, T = np.zeros((n, 2)), np.zeros(n)
                rows = ee._replace(
                    hist=hist,
                    spill=spill,
                    res=res,
                    fc=p.fc.copy(),
                    blk_bounds=np.array([0, n_blocks], np.int64),  # one task
                )
                args = (
                    rows,
                    bundles[0],
                    bundles[1],
                    consts,
                    sim.work[:1],
                    parts,
                    RowForces(F, T, True),
                )
                rows_t = best(lambda: contacts.pair_rows_serial(*args))  # noqa: B023
                rows_of = ee._replace(res=res)
                tally = acc.tally.copy()
                log = ev_log._replace(events=np.zeros((4 * len(p.a) + 16, scatter.N_EV)))
                targs = (rows_of, sim.x, sim.radius, parts, tally, log, 0.0, 0.0)

                def sc() -> None:
                    log.count[0] = 0  # noqa: B023
                    scatter.tally_pairs(*targs)  # noqa: B023

                sc_t = best(sc)
            except (TypeError, AttributeError, numba.core.errors.TypingError) as exc:
                print(f"  breakdown skipped: kernel signatures changed ({type(exc).__name__})")
                return []
            rows = len(p.a)
            out.append(
                [
                    label,
                    mode,
                    f"{step * 1e3:.2f}",
                    f"{rows_t * 1e3:.2f} ({rows_t / step * 100:.0f}%)",
                    f"{rows_t / rows * 1e9:.0f}",
                    f"{sc_t * 1e3:.3f} ({sc_t / step * 100:.1f}%)",
                    f"{(step - rows_t - sc_t) * 1e3:.2f}",
                    f"{rows:,} / {_counts(sim)[0]:,}",
                ]
            )
            print("  " + " | ".join(str(c) for c in out[-1]))
    return out


# -- main ------------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="shorter timings (under 5 minutes)")
    ap.add_argument("--no-write", action="store_true", help="print only; leave RESULTS.md")
    ap.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    ap.add_argument(
        "--cold-parallel",
        action="store_true",
        help="also compile the 2-thread kernels cold (minutes on 2 busy cores)",
    )
    a = ap.parse_args(argv)
    settle = settle_steps(a.quick)
    m = machine()
    started = time.perf_counter()
    cmd = "python benchmarks/throughput.py" + (" --quick" if a.quick else "")
    print(machine_line(m))
    print("# throughput")
    rows = throughput(tuple(a.sizes), settle, a.quick)
    layers = sorted({r["layer"] for r in rows if r["threads"] > 1})
    fit = scaling(rows)
    n_big = max(a.sizes)
    print(f"# element numbering (N = {n_big:,}, serial)")
    nums = numbering(n_big, settle, a.quick)
    print("# where a step's time goes (N = 1e4, serial)")
    n_mid = 10_000 if 10_000 in a.sizes else a.sizes[0]
    brk = breakdown(n_mid, settle)
    print("# model only what a scene requires")
    steps = 100 if a.quick else 200
    mod = model_only(n_mid, settle, steps, 1 if a.quick else 3)
    print("# compile time")
    comp = compile_times(cold_parallel=a.cold_parallel)
    elapsed = time.perf_counter() - started

    body = [
        "## Throughput (`benchmarks/throughput.py`)",
        "",
        f"Command: `{cmd}` ({elapsed:.0f} s). cem_core: {source_state()}.",
        machine_line(m),
        f"Numba threading layer of the 2-thread runs: {', '.join(layers) or '-'}"
        + ("" if layers == ["omp"] else " (**not omp**)")
        + ".",
        "",
        "Scene: settled drop-and-roll heaps (`benchmarks/common.py`: each disc rests on two "
        "supports, the floor or a side wall; contact overlaps preloaded to carry the weight; "
        f"then {settle} steps under gravity), d uniform in 0.16-0.30 cm, rho = 2.5 g/cm^3, "
        "kn = 1e7, ks = 0.25e7 dyn/cm^3, zeta = 1, mu = 0, dt = 2.5e-5 s, base and two side "
        "walls, g = 980 cm/s^2. The box is 7.3 cm wide per 1000 discs and about 8.5 cm tall "
        "at every N, so the contact count per disc is the same at every N. Contacts per disc "
        "= element-element rows with b > 0 over N (the wall rows are given apart); "
        "contact-steps/s counts both. Times are the best of "
        f"{2 if a.quick else 3} runs of `advance(steps)`, each from the settled state, "
        "neighbour rebuilds included; the serial and 2-thread runs of a row alternate, so "
        "that a slow spell of the shared machine hits both. Load average at the end: "
        + " ".join(Path("/proc/loadavg").read_text().split()[:3])
        + ".",
        "",
        throughput_table(rows),
        "",
        "### Cost against N",
        "",
        "Log-log slope of seconds per step against N (target 1.0 +/- 0.1).",
        "",
        table(
            ["contacts", "integration", "threads", "N", "contacts/disc", "slope", "in target"],
            fit,
        ),
        "",
        f"### Element numbering (N = {n_big:,}, serial, exact)",
        "",
        "The same packing numbered along a Z-order curve of cells one largest diameter wide "
        "(`cem_core.ordering.spatial_order`: what `cem run` does with every case, writing the "
        "results in the case's own numbering; the tables above use it) and in the order the "
        "discs were deposited, which scatters a contact's second disc across memory. Same "
        "timing as the throughput table.",
        "",
        table(
            [
                "contacts",
                "numbering",
                "ms/step",
                "particle-steps/s",
                "contacts/disc",
                "cost against Z-order",
            ],
            nums,
        ),
        "",
        "### Where a step's time goes (N = 1e4, serial)",
        "",
        "The contact-row kernel (`pair_rows_serial`: geometry, the law, history, the block "
        "tallies, the forces onto the elements) and the tally sum (`tally_pairs`) "
        "timed alone on the same rows, against `advance(1)` (CPU time, best "
        "of 5 x 5 calls); the rest is the wall rows, the integration and the guards. "
        f"Frictional: the cohesionless heap with mu = {FRICTION:g} between discs and on the "
        "walls.",
        "",
        table(
            [
                "contacts",
                "integration",
                "step [ms]",
                "pair rows [ms]",
                "ns per row",
                "tally sum [ms]",
                "rest [ms]",
                "rows / active",
            ],
            brk,
        )
        if brk
        else "(skipped: kernel signatures changed)",
        "",
        "### Model only what a scene requires",
        "",
        f"The N = {n_mid:,} packing at its settled positions (at rest, no history), serial, "
        f"{steps} steps through `cem_core.run`, output every 50 steps, best of "
        f"{1 if a.quick else 3} (by loop time). 'Loop' is the run's stepping loop "
        "(`RunSummary.wall_time_s`: steps, samples, guards); 'in the kernels' is the time "
        "spent inside `Simulation.advance` during that same loop, so the difference is the "
        "runner's own work, measured in one run and free of the machine's noise (single "
        "timings of the same work spread by up to 40% here). With outputs on that share is "
        "mostly writing them; with outputs off it is all that the absent parts and the runner "
        "cost (target <= 2%). Absent parts cost nothing inside the kernels: no walls is a "
        "zero-row wall table that is never entered, c = 0 skips the tension path of the law, "
        "g = 0 adds a zero. Start-up is the rest of the `run` call (validation, scene build, "
        "HDF5 set-up, final write). 'Part' is (full - variant) / full of the loop: what a part "
        "costs when present, on a scene whose motion changes with it (without side walls the "
        "heap spreads).",
        "",
        table(
            [
                "variant",
                "loop [ms/step]",
                "in the kernels [ms/step]",
                "runner's share of the loop",
                "start-up [s]",
                "part",
            ],
            mod,
        ),
        "",
        "### Compile time",
        "",
        "A fresh interpreter: import; build a 2-disc scene with a wall and `advance(1)` "
        "serially, then with 2 threads; then `cem_core.run` of the rebound example (4 "
        "steps). Cold: an empty NUMBA_CACHE_DIR"
        + ("" if a.cold_parallel else " (serial first step only; --cold-parallel for both)")
        + "; warm: the cache the measurements above filled. Target: warm first step <= 1 s.",
        "",
        table(
            [
                "start",
                "import [s]",
                "first step, serial [s]",
                "first step, 2 threads [s]",
                "first cem_core.run [s]",
                "process [s]",
                "uncacheable kernels",
            ],
            comp,
        ),
    ]
    text = "\n".join(body)
    print()
    print(text)
    if not a.no_write:
        write_section("throughput", text)
        print(f"\nwritten to {Path(__file__).resolve().parent / 'RESULTS.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
