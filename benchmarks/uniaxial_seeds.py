"""The paper's uniaxial claims seed by seed: ``python benchmarks/uniaxial_seeds.py
[--seeds 1 2 4 7] [--kinds 1 2 3] [--count N] [--set KEY=VALUE ...] [--jobs 2]
[--no-twice] [--section NAME] [--no-write]``.

Each example ``uniaxial-type1/2/3`` (cem_core/examples.py) with its specimen seed set (with
``--count``, a specimen of N discs of the same preparation and aspect), run as the example
runs, to its load drop, then (unless --no-twice) again from the start to twice the platen
travel at that peak without the load-drop rule, as tests/validation/test_rolling.py does.
Per run: the peak P, the travel at the peak, how the run ended, the broken contacts
(distinct pairs with a tension break) before the platen's touch, at the peak and at the end,
how much the specimen still moved when the platen touched it (kinetic over elastic energy),
its run time, and per seed
T2/T1 and T3/T1 of the peaks, against the issue's targets (Type 2's peak below Type 1's,
Type 3's at most 0.95 of Type 1's on every seed). The table is printed and written to the
``uniaxial-seeds`` section of ``benchmarks/RESULTS.md`` (``--section``; unless --no-write).
``--set`` changes every case as ``cem run --set`` does (a remedy's parameter, the platen's
speed). Runs are serial, ``--jobs`` at a time in separate processes. No number here is
asserted.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import machine, machine_line, source_state, table, write_section

from cem_core import results, run
from cem_core.errors import NumericalError
from cem_core.examples import uniaxial
from cem_core.loader import apply_overrides

T3_TARGET = 0.95  # issue 26: Type 3's peak <= 0.95 x Type 1's on every seed


def broken_pairs(path: Path) -> tuple[int, int, int]:
    """Distinct element pairs with a tension break before the platen's touch (the first P-H
    sample), by the peak of P and by the end (with no load on the platen, by its first
    sample)."""
    with results.open(path) as res:
        ph, breaks = res.ph(), res.breaks()
    assert ph is not None, f"{path} has no P-H curve"
    if breaks is None:
        return 0, 0, 0
    touch, peak_t = float(ph.time[0]), float(ph.time[int(np.argmax(ph.load))])
    before, at_peak = (len(breaks.pairs("tension", t)) for t in (touch, peak_t))
    return before, at_peak, len(breaks.pairs("tension"))


MOTION_WINDOW = 0.05  # [s] before the platen's touch, over which its motion is taken


def touch_motion(path: Path) -> tuple[float, float]:
    """Kinetic (translation and rotation) over elastic energy at the last sample before the
    platen's touch (the first P-H sample), and its largest value over the
    MOTION_WINDOW before: a specimen that still sways passes low at its turning points."""
    with results.open(path) as res:
        ph, e = res.ph(), res.energy()
    assert ph is not None, f"{path} has no P-H curve"
    t = e["kinetic"].time
    ratio = (e["kinetic"].value + e["rotational"].value) / np.maximum(e["elastic"].value, 1e-300)
    before = t < ph.time[0]
    window = before & (t >= ph.time[0] - MOTION_WINDOW)
    return float(ratio[before][-1]), float(ratio[window].max())


def _ended(case: dict[str, Any], path: Path) -> tuple[Any, str]:
    """The run's summary (None when a guard raised) and how it ended."""
    try:
        s = run(case, path)
    except NumericalError as exc:
        return None, f"guard: {exc}"
    return s, s.message if s.status == "complete" else f"{s.status}: {s.message}"


def one(seed: int, kind: int, count: int | None, twice: bool, changes: list[str]) -> dict[str, Any]:
    """The example of Type ``kind`` on specimen ``seed`` (of ``count`` discs; None: the
    example's) with ``changes`` (``--set``), and its run to twice its peak travel."""
    root = Path(tempfile.mkdtemp(prefix=f"uniaxial-s{seed}-t{kind}-"))
    sized = uniaxial(kind, seed=seed) if count is None else uniaxial(kind, count, seed)
    case = apply_overrides(sized, changes)
    path = root / "example.h5"
    s, ended = _ended(case, path)
    out: dict[str, Any] = {"seed": seed, "kind": kind, "ended": ended, "twice": "not run"}
    if s is None:
        return out
    before, at_peak, at_end = broken_pairs(path)
    out["touch"] = touch_motion(path)
    out.update(
        peak=s.peak_load,
        travel=s.peak_travel,
        reached=bool(s.peak_reached),
        before=before,
        at_peak=at_peak,
        at_end=at_end,
        wall=s.wall_time_s,
    )
    if twice and s.peak_reached:
        travel = round(2.0 * s.peak_travel, 4)
        case["stages"][-1]["stop"] = {"wall_travel": ["top", travel]}
        s2, ended2 = _ended(case, root / "twice.h5")
        done = s2 is not None and ended2.endswith(f"wall top travelled {travel} cm")
        out["twice"] = f"yes ({travel} cm)" if done else f"no: {ended2}"
        out["largest"] = largest_load(root / "twice.h5")
    return out


def largest_load(path: Path) -> tuple[float, float]:
    """The largest P [dyn/cm] of a run and the platen's travel [cm] there: past the load
    drop, P may climb again to a higher second peak."""
    with results.open(path) as res:
        ph = res.ph()
    assert ph is not None and ph.travel is not None, f"{path} has no P-H curve"
    k = int(np.argmax(ph.load))
    return float(ph.load[k]), float(ph.travel[k])


def _row(r: dict[str, Any]) -> list[Any]:
    if "peak" not in r:
        return [r["seed"], r["kind"], "-", "-", r["ended"], r["twice"], *["-"] * 6]
    touch = "{:.1e} ({:.1e})".format(*r["touch"])
    largest = "-" if "largest" not in r else "{:,.0f} ({:.3f})".format(*r["largest"])
    ended = "load drop" if r["ended"].endswith("load fell below 0.8 of its peak") else r["ended"]
    if r["peak"] is None:  # the platen met no load: the specimen fell apart before
        row = [r["seed"], r["kind"], "no load", "-", ended, r["twice"], r["before"]]
        row += [r["at_peak"], r["at_end"]]
        return [*row, largest, touch, f"{r['wall']:.1f}"]
    peak = f"{r['peak']:,.0f}" + ("" if r["reached"] else " (not reached)")
    travel = f"{r['travel']:.4f}"
    row = [r["seed"], r["kind"], peak, travel, ended, r["twice"], r["before"], r["at_peak"]]
    return [*row, r["at_end"], largest, touch, f"{r['wall']:.1f}"]


def _ratio(
    results: dict[tuple[int, int], dict[str, Any]], seed: int, kind: int, key: str = "peak"
) -> float | None:
    """Type ``kind``'s peak (``key`` "largest": its largest P to twice the travel) over Type
    1's on ``seed`` (None: one is missing)."""
    p1 = results.get((seed, 1), {}).get(key)
    pk = results.get((seed, kind), {}).get(key)
    if key == "largest" and p1 is not None and pk is not None:
        p1, pk = p1[0], pk[0]
    return None if p1 is None or pk is None else pk / p1


def _ratios(results: dict[tuple[int, int], dict[str, Any]], seeds: list[int]) -> list[list[Any]]:
    rows = []
    for seed in seeds:
        row: list[Any] = [seed]
        for kind, limit in ((2, 1.0), (3, T3_TARGET)):
            r = _ratio(results, seed, kind)
            met = r is not None and (r < limit if kind == 2 else r <= limit)
            row += ["-", "-"] if r is None else [f"{r:.3f}", "yes" if met else "**no**"]
        largest = _ratio(results, seed, 3, "largest")
        rows.append([*row, "-" if largest is None else f"{largest:.3f}"])
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 4, 7])
    ap.add_argument("--kinds", type=int, nargs="+", default=[1, 2, 3], choices=[1, 2, 3])
    ap.add_argument("--count", type=int, help="discs in the specimen (the example's)")
    ap.add_argument("--set", dest="changes", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--jobs", type=int, default=2, help="runs at once (2)")
    ap.add_argument("--no-twice", action="store_true", help="skip the runs to twice the travel")
    ap.add_argument("--section", default="uniaxial-seeds", help="RESULTS.md section")
    ap.add_argument("--no-write", action="store_true", help="print only; leave RESULTS.md")
    a = ap.parse_args(argv)
    m = machine()
    tasks = [(seed, kind) for seed in a.seeds for kind in a.kinds]
    results: dict[tuple[int, int], dict[str, Any]] = {}
    with ProcessPoolExecutor(max_workers=a.jobs) as pool:
        futures = {t: pool.submit(one, *t, a.count, not a.no_twice, a.changes) for t in tasks}
        for t, fut in futures.items():
            results[t] = fut.result()
            print(results[t], flush=True)
    runs = table(
        ["seed", "Type", "peak P [dyn/cm]", "travel at peak [cm]", "ended", "2 x peak travel",
         "broken before touch", "broken at peak", "broken at end",
         "largest P to 2 x travel (at [cm])", "K/E at touch (max 0.05 s before)", "run [s]"],
        [_row(results[t]) for t in tasks],
    )  # fmt: skip
    ratios = table(
        ["seed", "T2/T1", "T2 < T1", "T3/T1", f"T3 <= {T3_TARGET} T1", "T3/T1, largest P"],
        _ratios(results, a.seeds),
    )
    seeds = " ".join(str(s) for s in a.seeds)
    kinds = "" if a.kinds == [1, 2, 3] else " --kinds " + " ".join(map(str, a.kinds))
    changes = "".join(f" --set '{c}'" for c in a.changes)
    count = "" if a.count is None else f" --count {a.count}"
    text = "\n".join(
        [
            "## The uniaxial examples over specimen seeds (`benchmarks/uniaxial_seeds.py`)",
            "",
            f"Command: `python benchmarks/uniaxial_seeds.py --seeds {seeds}{kinds}{count}{changes}"
            + (" --no-twice" if a.no_twice else "")
            + f" --jobs {a.jobs}`.",
            machine_line(m),
            f"Source: {source_state()}.",
            "",
            "Each run is the example with `elements.seed` set (`--set elements.seed=N`); "
            "'2 x peak travel' is a second run from the start to twice the travel at the "
            "peak without the load-drop rule. Broken contacts: distinct pairs with a tension "
            "break. 'largest P to 2 x travel': the largest P of the second run, which may "
            "climb past the load drop to a higher second peak. 'K/E at touch': kinetic over "
            "elastic energy at the last sample before the platen touches, and its largest "
            "value in the 0.05 s before. 'run' is the wall time of the run to the load drop, "
            "on the machine as loaded above; the other numbers do not depend on the "
            "machine's load.",
            "",
            runs,
            "",
            ratios,
        ]
    )
    print(text)
    if not a.no_write:
        write_section(a.section, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
