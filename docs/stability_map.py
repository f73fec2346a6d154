"""Run the stability matrix of tests/validation/test_extremes_*.py, write docs/STABILITY.md.

    python docs/stability_map.py            # the quick matrix (what CI runs)
    python docs/stability_map.py --full     # every cell
    python docs/stability_map.py -o FILE    # write somewhere else

The cells, their references and tolerances are those of the test modules, imported from
their files (tests/validation/extremes_common.py gathers them), so the map and the tests
cannot disagree. Each cell is run once through
:func:`cem_core.run`; its verdict is the test's verdict.
"""

from __future__ import annotations

import argparse
import importlib
import math
import platform
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path
from types import ModuleType
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
TESTS = ROOT / "tests" / "validation"


def load_matrix() -> ModuleType:
    """tests/validation/extremes_common, imported as pytest imports it (the family files
    import it by that name)."""
    sys.path.insert(0, str(TESTS))
    return importlib.import_module("extremes_common")


FORMULAS = r"""
## How `critical_dt` is computed

From the docstring of `cem_core/stability.py` and docs/MODEL.md Four limits; the
smallest counts (docs/AMBIGUITIES.md C12), for every class of contact (element–element per
material pair, element–wall per wall), at the approach speed `v` = `guards.impact_speed`,
else the fastest initial element or wall speed, and at least 1 cm/s.

**Linear (Jury) limit.** Leapfrog with the lagged dashpot of eq. (4) gives, for one contact
of tangent stiffness `K` on a mass `m`, the recursion
x_{n+1} = (2 − Ω² − 2ζΩ) x_n − (1 − 2ζΩ) x_{n−1}, Ω = ω Δt, ω² = K/m. The Jury conditions give
stability iff

    Ω < Ω_c(ζ) = 2 (√(1 + ζ²) − ζ)        (2 at ζ = 0, 1.236 at ζ = 0.5, 0.828 at ζ = 1)

with the peak tangent stiffness of a normal impact K = max(k_n, 3 k_s) b_max (§4a:
dF_n/dδ = k_n b; 3 k_s b/m is the shear–rotation mode of a disc), b_max = 2 √(2 r* δ_max),
δ_max = (15 m_eff v² / (16 k_n √(2 r*)))^{2/5}, on the reduced mass m_eff of the pair (the
element's mass for a wall): Δt_lin = Ω_c(ζ) / √(K/m_eff).

**First-step limit.** Regions I–III are classified on f, damping included (A10), and b(t − Δt)
is tiny at the first contact step, so η = 2ζ √(m k_n / b) widens region I to
δ_eff = δ₁ + η v / k_n. With δ₁ = v Δt / 2, b₁ = 2 √(2 r* δ₁) and K = (4/3) k_n √(2 r*), the
step is unstable when its impulse exceeds the momentum:

    K δ_eff^{3/2} Δt  >  m_eff v        (η with the smaller mass, eq. 5; solved by bisection)

This is what sets the paper's ≈ 1e−4 s for the rebound case (k_n = 2e7, ζ = 1: 8.8e−5 s;
docs/MODEL.md table: 2.2e−4, 8.8e−5, 3.5e−5 s for k_n = 2e6, 2e7, 2e8 at ζ = 1).

**Contact time.** Without damping the linear bound is unstable in practice from about a
quarter of the contact time (§4b: ≈ 4e−4 s for ζ = 0, against the bound's 7.5e−4 s), so
Δt ≤ t_c / 4 with t_c = 2.9433 δ_max / v (§4a).

**Overlaps at the start.** The linear limit of the contacts present at t = 0, with
b0 = 2 √(2 r* δ0) and ω² ≤ max_i Σ_c max(k_n, 3 k_s) b0 (1/m_i + 1/m_j).

**While running** (`running_limit`, every `guards.check_every` steps): the same coupled
linear limit from the current contact widths b (the larger of b now and b(t − Δt)).
`dt: auto` is `dt_safety` (0.2, from the measured trade-off) × critical_dt, fixed for the run.
"""


FINDINGS = """
## What the failing cells found when this map was first made, and how each was fixed

The verdicts above are regenerated on every run and are the current truth. All eight
findings below were fixed in cem_core (docs/AMBIGUITIES.md C12–C15): the reduced mass and the
contact time in critical_dt (1, 3), the start overlaps (2), the coupled running limit (4), a
kinetic-energy blow-up guard and f_s²/2k_s at capped points (5), the overlap guard and the
start-time impact check (6), the wall checks and remedies (7), and round-off tolerance at
segment ends (8). `allow_unstable` runs that complete inaccurate are marked in the file
(`warnings`), never silent (C14).

1. **critical_dt is optimistic for element pairs**: the linear limit uses the smaller mass
   where the relative motion of a pair has the reduced mass (ω is √2 higher for equal discs),
   and the first-step impulse is compared with m_small v instead of m_eff v
   (`dt0.9-zeta0-pair`, `dt0.5-zeta1-pair`, `dt0.9-zeta1-pair`).
2. **critical_dt ignores initial overlaps** (bonded assemblies, pre-stressed packings): it
   is computed for a 1 cm/s impact only, so `dt: auto` releases an overlap of r/2 with 2.6×
   the stored energy and throws a k_n = 1e12 bonded pair apart in three steps
   (`overlap*`, `auto-bonded-pair-*`).
3. **At ζ = 0 the first-step limit sits at the edge of accuracy**: 0.9 × critical_dt gives
   a rebound with 27 % more energy than the impact (`dt0.9-zeta0`); docs/MODEL.md puts the
   simulated limit at ≈ 4e−4 s, 0.56 × critical_dt.
4. **running_limit under-estimates ω** (Σ k b / m_i per element instead of a bound over the
   coupled contacts, ω² ≤ max_i Σ_c k_c (1/m_i + 1/m_j)) and reads b from the result rows,
   which a neighbour rebuild zeroes: a squeezed column blows up 25 steps after its true limit
   fell below dt, and the guard never fires (`test_guard_dt_as_contacts_stiffen`).
5. **The energy guard** runs only every `check_every` steps and never at the end (a 20-step
   run that multiplies the energy by 1e5 ends `complete`: `dt10-zeta0-allow_unstable`), and
   it trips falsely on sound runs: the elastic energy it balances counts ½ k_s u_s² at capped
   (sliding) points and the literal law's shear at rotated contacts, so a disc sliding down an
   incline or rocking on a wall is stopped with EnergyBlowUp (`mu0-incline`, `mu0.89-incline`,
   `spin-w30`).
6. **No range check on the overlap during a run**: an impact at 1e3 cm/s with k_n = 2e7 reaches
   δ = 1.6 r (the centre passes the wall plane), with k_n = 1e3 two discs pass through each
   other; both end `complete` (`v1000-*`, `pair-v1000-*`).
7. **Scene checks**: an overlap with a wall beyond r/2, even a centre exactly on the wall, is
   accepted (`overlap0.51r-wall`, `overlap1r-wall`); the overlap and coincident-centre
   CaseErrors suggest no remedy.
8. **Segment ends are a knife edge** (C5): a disc resting exactly at s = 0 drifts 4e−23 cm off
   by round-off and falls through the segment (`segment-end-x0`; s = L happens to hold).
9. **The runtime guards' files and messages**: on NaN/inf the runner writes the non-finite state
   to the file before raising (`test_guard_non_finite_state`); RotationTooLarge and
   HistoryOverflow give no numbers (θ_max, the number of stored intervals); a blow-up that
   throws a pair through itself is reported as RotationTooLarge.
"""


def _fmt(x: float) -> str:
    return f"{x:.4g}" if math.isfinite(x) else str(x)


def _git() -> str:
    try:
        rev = subprocess.run(
            ["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(ROOT), "status", "--porcelain", "--", "cem_core"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        return rev + (" (cem_core modified in the working tree)" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def _verdict(res: Any) -> str:
    return "✅" if res.ok else "❌"


def _short(res: Any) -> str:
    """A cell of the dt map: outcome and the rebound energy."""
    outcome = res.outcome
    metric = next((m for m in res.metrics if m.name.startswith("e^2")), None)
    if outcome == "complete" and metric is not None:
        return f"{_verdict(res)} e²={metric.value:.3g}"
    if outcome == "complete":
        return f"{_verdict(res)} complete"
    return f"{_verdict(res)} {outcome}"


def dt_map(results: dict[str, Any], mod: ModuleType) -> list[str]:
    lines = [
        "## The Δt map (rebound of §4b: a d = 0.16 cm disc at 1 cm/s; and an equal pair)",
        "",
        "Each entry: verdict, then the outcome — the rebound energy e² = (V'/V)² of a completed "
        f"run (must be within {mod.TOL_E} of the reference e_ref², see below) or the error "
        "raised. Above 1, the first line is the default (the case must be refused with a "
        "CaseError naming `dt`), the second the same case with `allow_unstable: true` "
        "(accurate, or a typed NumericalError).",
        "",
    ]
    ratios = mod.RATIOS
    lines.append("| case | e_ref | " + " | ".join(f"Δt/crit = {r:g}" for r in ratios) + " |")
    lines.append("|---|---|" + "---|" * len(ratios))
    rows = [(f"wall, ζ = {z:g}", f"-zeta{z:g}", z, False) for z in mod.ZETAS]
    rows += [(f"pair, ζ = {z:g}", f"-zeta{z:g}-pair", z, True) for z in (0.0, 1.0)]
    for label, suffix, zeta, pair in rows:
        cells = []
        for r in ratios:
            base = f"dt{r:g}{suffix}"
            if base in results:
                cells.append(_short(results[base]))
            elif f"{base}-refused" in results:
                a = results[f"{base}-refused"]
                b = results.get(f"{base}-allow_unstable")
                cells.append(_short(a) + ("<br>" + _short(b) if b is not None else ""))
            else:
                cells.append("—")
        if not any(c != "—" for c in cells):
            continue
        e_ref = mod.plateau(zeta, pair=pair) if (pair or zeta in mod.E_PLATEAU_DOC) else None
        if e_ref is None and any(f"dt{r:g}{suffix}" in results for r in ratios):
            e_ref = mod.plateau(zeta)
        ref = f"{e_ref**2:.3g}" if e_ref is not None else "—"
        lines.append(f"| {label} | {ref} | " + " | ".join(cells) + " |")
    return lines


def axis_tables(results: dict[str, Any], mod: ModuleType) -> list[str]:
    by_axis: dict[str, list[Any]] = defaultdict(list)
    for res in results.values():
        by_axis[res.cell.axis].append(res)
    lines = ["## Every cell, by axis", ""]
    for axis, rows in by_axis.items():
        lines += [
            f"### {axis}",
            "",
            "| cell | expected | outcome | measured (reference, tolerance) | s |",
            "|---|---|---|---|---|",
        ]
        for res in rows:
            c = res.cell
            expected = {
                "stable": "stable + accurate",
                "error": "typed error",
                "either": "accurate or typed error",
            }[c.expect]
            if c.expect != "stable":
                expected += " (" + "/".join(e.__name__ for e in c.errors) + ")"
            measured = "; ".join(str(m) if m.ok else f"**{m}**" for m in res.metrics)
            extra = [p for p in res.problems if not p.startswith("inaccurate")]
            if extra:
                text = "; ".join(extra).replace("|", "\\|")[:400]
                measured = (measured + "<br>" if measured else "") + f"**{text}**"
            note = f" ({c.note})" if c.note and c.expect != "either" else ""
            lines.append(
                f"| {_verdict(res)} `{c.id}`{note} | {expected} | {res.outcome} "
                f"| {measured} | {res.seconds:.2f} |"
            )
        lines.append("")
    return lines


def limits_table(mod: ModuleType) -> list[str]:
    """critical_dt of the reference cases, with the §4b numbers it must reproduce."""
    import cem_core

    lines = [
        "## Measured critical_dt",
        "",
        "| case | critical_dt [s] | dt auto [s] | contact time t_c [s] (§4a) | t_c / critical_dt |",
        "|---|---|---|---|---|",
    ]
    for zeta in mod.ZETAS:
        for kn in (1e3, mod.KN_W, 1e12):
            doc = mod.wall_impact(kn=kn, zeta=zeta)
            crit = cem_core.critical_dt(cem_core.load_case({**doc, "dt": "auto"}))
            tc = mod.contact_time(kn, mod.M, mod.R, 1.0)
            lines.append(
                f"| wall impact, k_n = {kn:.0e}, ζ = {zeta:g}, v = 1 cm/s | "
                f"{_fmt(crit)} | {_fmt(0.25 * crit)} | {_fmt(tc)} | "
                f"{tc / crit:.3g} |"
            )
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--full", action="store_true", help="run every cell (default: quick)")
    ap.add_argument("-o", "--out", type=Path, default=ROOT / "docs" / "STABILITY.md")
    args = ap.parse_args(argv)
    mod = load_matrix()
    cells = [c for c in mod.matrix() if args.full or c.quick]
    results: dict[str, Any] = {}
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for cell in cells:
            res = mod.evaluate(cell, Path(tmp))
            results[cell.id] = res
            mark = "ok  " if res.ok else "FAIL"
            print(f"{mark} {cell.id:40s} {res.outcome:18s} {res.seconds:6.2f} s", flush=True)
    wall = time.perf_counter() - started
    failed = [r for r in results.values() if not r.ok]
    import numba

    import cem_core

    head = [
        "# Stability map",
        "",
        "Generated by `python docs/stability_map.py"
        + (" --full" if args.full else "")
        + "` — do not edit by hand. The cells, references and tolerances are those of "
        "`tests/validation/test_extremes_*.py`, one file a family (the docstring of "
        "`extremes_common.py` states the tolerances); `pytest tests/validation/test_extremes_*.py` "
        "runs the quick set, `--full` all.",
        "",
        f"* {'full' if args.full else 'quick'} matrix: {len(results)} cells, "
        f"{len(results) - len(failed)} hold, {len(failed)} fail; {wall:.0f} s on "
        f"{platform.machine()} (Python {platform.python_version()}, numba {numba.__version__}, "
        f"cem {cem_core.__version__}, commit {_git()})",
        "* a cell holds when the run is stable and accurate to its tolerance, or stops with the "
        "expected typed error whose message names the cause and a remedy; in every case the "
        "HDF5 file must be free of NaN/inf, say `complete`/`failed` accordingly, and record "
        "`allow_unstable` in `/parameters/provenance`.",
        "",
    ]
    fails = ["## Cells that fail (each is a defect of cem_core, reported on issue 7)", ""]
    fails += [
        f"* `{r.cell.id}` ({r.outcome}): " + "; ".join(r.problems).replace("|", "\\|")
        for r in failed
    ] or ["* none"]
    body = (
        head
        + dt_map(results, mod)
        + [""]
        + FORMULAS.strip("\n").splitlines()
        + [""]
        + limits_table(mod)
        + [""]
        + fails
        + [""]
        + FINDINGS.strip("\n").splitlines()
        + [""]
        + axis_tables(results, mod)
    )
    args.out.write_text("\n".join(body).rstrip() + "\n", encoding="utf-8")
    print(f"{len(results)} cells, {len(failed)} failing, {wall:.0f} s -> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
