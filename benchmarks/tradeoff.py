"""Speed against accuracy: ``python benchmarks/tradeoff.py [--quick] [--no-write]`` (issue 6).

Every knob a user turns - the time step dt, the integration of eq. (10) (exact, or N sampled
cells) and the law variant - is measured as error against cost on five problems, each error
against a reference that says where it comes from:

* ``rebound`` (the example: a d = 0.16 disc onto a wall at 1 cm/s), through ``cem_core.run``:
  zeta_n = 1: V'/V against the converged plateau, the Richardson extrapolation dt -> 0 of
  runs at the paper's dt / 64, / 128, / 256 (exact); zeta_n = 0: V'/V against the analytic 1,
  and the contact time against 2.9433 delta_max / v (docs/MODEL.md
* Bonded pull-off (§4c, set-up of tests/validation/test_bond.py): the peak tension against
  the closed form, for a ductile (delta0 = 0.01, 2666.7 dyn) and a brittle (delta0 = 0.001,
  1669.6 dyn) bond.
* 5-disc chain, pinned, P = 0.1 dyn (§4d, set-up of tests/validation/test_bar.py): the mid
  deflection against 5 d^2/(4 K_theta) + 1/K_s = 5.9757e-4 cm/dyn.
* ``uniaxial-type1`` on a reduced specimen (1.5 cm wide, 60 discs): peak P, H at the peak
  (relative to the platen travel at the reference peak) and the RMS difference of the P-H
  curve (on H, relative to the reference peak) against the run at dt / 16 with exact
  integration (also in --quick, which runs fewer points). One prepared specimen is shared
  by every point; errors below the reference's own uncertainty (its difference to runs at
  0.9, 0.8 and 2 x its step) are not counted by the rules.

The grid is dt = {8, 4, 2, 1, 1/2, 1/4, 1/8, 1/16} x the paper's 2.5e-5 s (the issue's six
values, and 8 and 4 to cross critical_dt; the rebound also 32, 16 and 12; --quick drops
dt < 1/2 for the chain and dt < 1/4 and sampled 8, 32 for the uniaxial), each also as a
fraction of the case's ``critical_dt`` (the estimate behind ``dt: "auto"``); integration
exact and sampled 4, 8, 16, 32, 64; the energy-consistent law against the paper's with exact
integration. For each point: CPU time (``time.process_time``, serial, kernels warm) and wall
time, contact-steps/s (on CPU time), whether the run stayed stable and the energy balance
error (the runner's definition). From the table it chooses the safety factor behind
``dt: "auto"``, the default integration and two presets (rules in :func:`choose`). The
table, the choices and ``docs/figures/tradeoff.png`` go to the tradeoff section of
``benchmarks/RESULTS.md`` (unless --no-write).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numba
import numpy as np
import tradeoff_cases as tc
from common import RESULTS, source_state, write_section
from tradeoff_grid import (
    ACCURATE_TOL,
    EXCLUDED_CASES,
    FACTORS,
    FAST_TOL,
    INTEGRATIONS,
    LAWS,
    PAPER_DT,
    REBOUND_FACTORS,
    TOL,
    ZETA1,
    by_case,
    ok,
)
from tradeoff_report import (
    case_tables,
    choice_text,
    mode_name,
    pct,
    plot,
    recommended,
    rupture_work,
    verification_table,
)

ROOT = Path(__file__).resolve().parents[1]
FIGURE = ROOT / "docs" / "figures" / "tradeoff.png"


def log(msg: str) -> None:
    print(msg, flush=True)


def loadavg() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "?"


# --------------------------------------------------------------------------------------------
# the grid
# --------------------------------------------------------------------------------------------
def warm_up(tmp: Path) -> None:
    """Load every kernel (exact and sampled, both laws) before anything is timed."""
    for n in (0, 4):
        for law in LAWS:
            tc.rebound_point(1.0, PAPER_DT, n, law, tmp, every=1000, timed=False)
            tc.pull_off_point(0.01, 8 * PAPER_DT, n, law, 1.0)


def rebound_points(tmp: Path, quick: bool) -> tuple[list[tc.Point], dict[str, Any]]:
    pts: list[tc.Point] = []
    # zeta = 1: the plateau reference, dt -> 0 by Richardson extrapolation of three runs
    fine = [PAPER_DT / k for k in (64, 128, 256)]
    e = [tc.rebound_point(1.0, dt, 0, "paper", tmp, every=1000, timed=False) for dt in fine]
    v = [p.values["v_ratio"] for p in e]
    order = math.log((v[1] - v[0]) / (v[2] - v[1])) / math.log(2.0)
    plateau = v[2] + (v[2] - v[1]) / (2.0**order - 1.0)
    ref1 = {"fine": list(zip(fine, v, strict=True)), "order": order, "plateau": plateau}
    log(f"  zeta=1 plateau: V'/V = {v} at dt = {fine}; order {order:.2f}, e -> {plateau:.5f}")
    for f in REBOUND_FACTORS:
        for n in INTEGRATIONS:
            p = tc.rebound_point(1.0, f * PAPER_DT, n, "paper", tmp, every=1)
            p.errors = {"V'/V": abs(p.values["v_ratio"] - plateau) / plateau}
            pts.append(p)
    # zeta = 0: against the analytic e = 1 and t_c = 2.9433 delta_max / v
    d_max, t_c = tc.closed_form_impact()
    for f in REBOUND_FACTORS:
        for n in INTEGRATIONS:
            for law in LAWS if n == 0 else ("paper",):
                p = tc.rebound_point(0.0, f * PAPER_DT, n, law, tmp, every=1)
                p.errors = {
                    "V'/V": abs(p.values["v_ratio"] - 1.0),
                    "t_c": abs(p.values["t_c"] - t_c) / t_c,
                }
                pts.append(p)
    log(f"  rebound: {len(pts)} points")
    return pts, {**ref1, "delta_max": d_max, "t_c": t_c}


def pull_off_points(quick: bool) -> list[tc.Point]:
    crit = tc.pull_off_critical_dt()
    pts = []
    for d0 in (0.01, 0.001):
        for f in FACTORS:
            for n in INTEGRATIONS:
                for law in LAWS if n == 0 else ("paper",):
                    p = tc.pull_off_point(d0, f * PAPER_DT, n, law, crit)
                    ref = tc.pull_off_closed_form(p.values["d0"])
                    p.values["closed"] = ref
                    p.errors = {"peak": abs(p.values["peak"] - ref) / ref}
                    pts.append(p)
    log(f"  pull-off: {len(pts)} points")
    return pts


def chain_points(quick: bool) -> list[tc.Point]:
    crit = tc.chain_critical_dt()
    factors = [f for f in FACTORS if f >= 0.5] if quick else FACTORS
    pts = []
    for f in factors:
        for n in INTEGRATIONS:
            for law in LAWS if n == 0 else ("paper",):
                p = tc.chain_point(f * PAPER_DT, n, law, crit)
                d = p.values["deflection"]
                p.errors = {"deflection": abs(d - tc.CHAIN_CLOSED) / tc.CHAIN_CLOSED}
                pts.append(p)
        log(f"  chain dt = {f:g} x paper done (load {loadavg()})")
    return pts


def _end_of_test(p: tc.Point, h_peak_ref: float) -> None:
    """A run stopped by the overlap guard (OverlapTooLarge: delta > r/2, the law's range)
    after the curve passed the reference peak has crushed the specimen: the end of the test,
    not an instability."""
    if p.values["overlap_end"] and p.values["h_end"] < h_peak_ref:
        p.stable = True
        p.note = p.note.replace(
            "OverlapTooLarge",
            f"crushed: OverlapTooLarge at H = {p.values['h_end']:.4f}, after the peak",
        )


UNIAXIAL_METRICS = ("peak P", "H at peak", "P-H RMS")


def _raw_uniaxial_errors(p: tc.Point, ref: tc.Point) -> dict[str, float]:
    travel = ref.values["h0"] - ref.values["h_peak"]
    return {
        "peak P": abs(p.values["peak"] - ref.values["peak"]) / ref.values["peak"],
        "H at peak": abs(p.values["h_peak"] - ref.values["h_peak"]) / travel,
        "P-H RMS": tc.ph_rms(p.values["H"], p.values["P"], ref.values["H"], ref.values["P"]),
    }


def _uniaxial_errors(p: tc.Point, ref: tc.Point) -> None:
    """Errors against the reference run; the rules use the part beyond the reference's
    reproducibility floor, sqrt(max(0, e^2 - floor^2)) (see uniaxial_points)."""
    _end_of_test(p, ref.values["h_peak"])
    if not p.stable:
        p.errors = dict.fromkeys(UNIAXIAL_METRICS, math.inf)
        p.raw_errors = dict(p.errors)
        return
    p.raw_errors = _raw_uniaxial_errors(p, ref)
    floor = ref.values["floor"]
    p.errors = {k: math.sqrt(max(0.0, e * e - floor[k] ** 2)) for k, e in p.raw_errors.items()}


def _stop_text(case: Any) -> str:
    stop = next(st for st in case.stages if st.name == "compress").stop
    out = []
    if stop and stop.wall_travel:
        out.append(f"{stop.wall_travel[1]:g} cm of platen travel")
    if stop and stop.load_drop:
        out.append(f"P < {stop.load_drop:g} × its peak after {stop.load_drop_after:g} cm")
    return " or ".join(out) or "the case's duration"


def uniaxial_points(quick: bool) -> tuple[list[tc.Point], dict[str, Any]]:
    spec = tc.prepare_specimen()
    log(f"  specimen prepared ({len(spec.sim.radius)} discs, {spec.prep_cpu_s:.1f} s CPU)")
    ref_factor = 0.0625
    ref = tc.uniaxial_point(spec, ref_factor * PAPER_DT, 0, "paper")
    _end_of_test(ref, ref.values["h_peak"])
    ref.values["reference"] = 1.0
    ref.note = ("the reference; " + ref.note).rstrip("; ")
    # The floor below which an error against this reference is not resolved: (a) the
    # sub-step timing of the bond breaks, from runs at 0.9 and 0.8 x the reference step;
    # (b) the reference's own step error, estimated (first order) by its difference to the
    # run at twice its step. floor = sqrt(mean(a^2) + b^2) per metric.
    twins = []
    for k in (0.9, 0.8):
        t = tc.uniaxial_point(spec, k * ref_factor * PAPER_DT, 0, "paper")
        _end_of_test(t, ref.values["h_peak"])
        twins.append(_raw_uniaxial_errors(t, ref) if t.stable else {})
    double = tc.uniaxial_point(spec, 2 * ref_factor * PAPER_DT, 0, "paper")
    _end_of_test(double, ref.values["h_peak"])
    conv = _raw_uniaxial_errors(double, ref) if double.stable else {}
    ref.values["floor"] = {
        m: math.sqrt(
            (np.mean([tw[m] ** 2 for tw in twins]) if all(twins) else 0.0)
            + (conv[m] ** 2 if conv else 0.0)
        )
        for m in UNIAXIAL_METRICS
    }
    ref.values["twins"] = twins
    ref.values["conv"] = conv
    log(f"  floor: {ref.values['floor']} (twins {twins}, 2x step {conv})")
    travel = ref.values["h0"] - ref.values["h_peak"]
    log(
        f"  reference dt/{1 / ref_factor:g}: peak {ref.values['peak']:.5g} dyn at H "
        f"{ref.values['h_peak']:.5g} cm, {ref.cpu_s:.1f} s CPU"
    )
    factors = [f for f in FACTORS if f >= 0.25] if quick else FACTORS
    ints = (0, 4, 16, 64) if quick else INTEGRATIONS
    pts = []
    for f in factors:
        for n in ints:
            for law in LAWS if (n == 0 and f == 1.0) else ("paper",):
                p = (
                    ref
                    if (f == ref_factor and n == 0 and law == "paper")
                    else (tc.uniaxial_point(spec, f * PAPER_DT, n, law))
                )
                if p is not ref:
                    _uniaxial_errors(p, ref)
                pts.append(p)
        log(f"  uniaxial dt = {f:g} x paper done (load {loadavg()})")
    ref.errors = dict.fromkeys(UNIAXIAL_METRICS, 0.0)
    if quick:
        pts.append(ref)
    return pts, {
        "ref": ref,
        "spec": spec,
        "factor": ref_factor,
        "peak": ref.values["peak"],
        "h_peak": ref.values["h_peak"],
        "travel": travel,
        "floor": ref.values["floor"],
        "overlap_end": bool(ref.values["overlap_end"]),
        "h_end": ref.values["h_end"],
        "stop": _stop_text(spec.case),
        "twins": ref.values["twins"],
        "conv": ref.values["conv"],
        "cpu": ref.cpu_s,
        "prep_cpu": spec.prep_cpu_s,
        "critical_dt": spec.critical_dt,
    }


# --------------------------------------------------------------------------------------------
# choices
# --------------------------------------------------------------------------------------------
def safe_bounds(pts: list[tc.Point], tol: float) -> tuple[float | None, float]:
    """(the largest dt/critical_dt of the grid up to which every point passes, or None if the
    smallest already fails; the next grid fraction, which fails, or inf)."""
    best = None
    for p in sorted(pts, key=lambda q: q.dt):
        if p.values.get("reference"):
            continue  # error 0 by definition: no evidence
        if not ok(p, tol):
            return best, p.dt_frac
        best = p.dt_frac
    return best, math.inf


def at_fraction(pts: list[tc.Point], frac: float) -> list[tc.Point]:
    """Per case, the points of the largest grid dt with dt/critical_dt <= frac (+ round-off)."""
    out = []
    for case_pts in by_case(pts).values():
        below = [p.dt for p in case_pts if p.dt_frac <= frac * (1 + 1e-9)]
        if below:
            out += [p for p in case_pts if p.dt == max(below)]
    return out


def mode_cost(pts: list[tc.Point], n: int) -> float:
    """CPU seconds per contact-step of integration n on the uniaxial case (the one with many
    contacts in every region state; the other cases have one to four contacts)."""
    sel = [
        p
        for p in pts
        if p.n_sample == n
        and p.law == "paper"
        and p.case.startswith("uni")
        and p.stable
        and p.contact_steps > 0
    ]
    return float(np.median([p.cpu_s / p.contact_steps for p in sel])) if sel else math.inf


def choose(pts: list[tc.Point]) -> dict[str, Any]:
    """The rules:

    * dt_safety: per case, the largest dt/critical_dt of the grid up to which every point
      (exact, paper law) is stable with every reference error < 1%; the grid brackets the
      answer between the smallest of these and the smallest first failing fraction.
      :func:`verify` then runs every case at round factors (NICE) inside the bracket, from
      the top, and keeps the first at which all pass.
    * integration: the cheapest mode (CPU per contact-step on the uniaxial case) whose every
      reference error is < 1% at the bracket's lower end (each case at its largest grid dt
      within it; at its smallest grid dt when the bracket starts below the grid);
      "none" if no mode passes (then exact is verified).
    * fast / accurate: the same rules with 5% / 0.1%.
    """
    pts = [p for p in pts if p.case not in EXCLUDED_CASES]
    exact = [p for p in pts if p.n_sample == 0 and p.law == "paper"]
    out: dict[str, Any] = {}
    for name, tol in (("default", TOL), ("fast", FAST_TOL), ("accurate", ACCURATE_TOL)):
        bounds = {c: safe_bounds(ps, tol) for c, ps in by_case(exact).items()}
        per_case = {c: b[0] for c, b in bounds.items()}
        below = [c for c, f in per_case.items() if f is None]
        lower = None if below else min(per_case.values())
        upper = min(b[1] for b in bounds.values())
        if lower is not None:
            here = [p for p in at_fraction(pts, lower) if p.law == "paper"]
        else:  # every case at its smallest grid dt
            here = []
            for ps in by_case(pts).values():
                ps = [p for p in ps if p.law == "paper" and not p.values.get("reference")]
                here += [p for p in ps if p.dt == min(q.dt for q in ps)]
        modes = []
        cases_here = {p.case for p in here}
        for n in INTEGRATIONS:
            sel = [p for p in here if p.n_sample == n and not p.values.get("reference")]
            if sel and {p.case for p in sel} == cases_here and all(ok(p, tol) for p in sel):
                modes.append(n)
        costs = {n: mode_cost(pts, n) for n in INTEGRATIONS}
        mode = min(modes, key=lambda n: costs[n]) if modes else None
        out[name] = {
            "tol": tol,
            "per_case": per_case,
            "dt_safety": lower,
            "upper": upper,
            "below_grid": below,
            "passing_modes": modes,
            "integration": mode,
            "costs": costs,
        }
    return out


NICE = (
    1.0,
    0.75,
    0.5,
    0.4,
    0.3,
    0.25,
    0.2,
    0.15,
    0.1,
    0.075,
    0.05,
    0.04,
    0.03,
    0.025,
    0.02,
    0.015,
    0.01,
    0.0075,
    0.005,
)


def verify_point(case: str, safety: float, n: int, ctx: dict[str, Any]) -> tc.Point:
    """One case at dt = safety x its critical_dt (what ``dt: "auto"`` runs), with errors."""
    crit = ctx["crit"][case]
    dt = safety * crit
    if case == ZETA1:
        p = tc.rebound_point(1.0, dt, n, "paper", ctx["tmp"], every=1)
        p.errors = {"V'/V": abs(p.values["v_ratio"] - ctx["plateau"]) / ctx["plateau"]}
    elif case.startswith("rebound"):
        p = tc.rebound_point(0.0, dt, n, "paper", ctx["tmp"], every=1)
        p.errors = {
            "V'/V": abs(p.values["v_ratio"] - 1.0),
            "t_c": abs(p.values["t_c"] - ctx["t_c"]) / ctx["t_c"],
        }
    elif case.startswith("pull-off"):
        d0 = float(case.split("=")[1])
        p = tc.pull_off_point(d0, dt, n, "paper", crit)
        ref = tc.pull_off_closed_form(p.values["d0"])
        p.values["closed"] = ref
        p.errors = {"peak": abs(p.values["peak"] - ref) / ref}
    elif case.startswith("chain"):
        p = tc.chain_point(dt, n, "paper", crit)
        d = p.values["deflection"]
        p.errors = {"deflection": abs(d - tc.CHAIN_CLOSED) / tc.CHAIN_CLOSED}
    else:
        p = tc.uniaxial_point(ctx["spec"], dt, n, "paper")
        _uniaxial_errors(p, ctx["uref"])
    return p


def verify(
    choice: dict[str, Any], ctx: dict[str, Any], names: tuple[str, ...]
) -> dict[str, list[tc.Point]]:
    """Run every case at dt = v x critical_dt for the round factors v (NICE) below the
    grid's first failing fraction, from the top, with the chosen integration; keep the first
    v at which every case passes (at most four tries)."""
    out: dict[str, list[tc.Point]] = {}
    for name in names:
        c = choice[name]
        n = 0 if c["integration"] is None else c["integration"]
        candidates = [v for v in NICE if v < c["upper"] * (1 - 1e-9)][:4]
        pts: list[tc.Point] = []
        passed, safety = False, None
        for v in candidates:
            pts = [verify_point(case, v, n, ctx) for case in ctx["crit"]]
            bad = [p.case for p in pts if p.case not in EXCLUDED_CASES and not ok(p, c["tol"])]
            passed = not bad
            verdict = "fails: " + ", ".join(bad) if bad else "passes"
            log(f"  {name}: dt_safety {v:g}, {mode_name(n)}: {verdict}")
            safety = v
            if passed:
                break
        c["verified_safety"] = safety
        c["verified_integration"] = n
        c["verified"] = passed
        out[name] = pts
    return out


def zeta1_needed_dt(ref: dict[str, Any], tol: float = TOL) -> float:
    """dt [s] at which the zeta = 1 restitution error reaches tol, from the fit
    e(dt) = e_inf - A dt^p of the three reference runs."""
    _, _, (d3, v3) = ref["fine"]
    p = ref["order"]
    a = (ref["plateau"] - v3) / d3**p
    return (tol * ref["plateau"] / a) ** (1.0 / p)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="a subset, under 5 minutes")
    ap.add_argument(
        "--no-write", action="store_true", help="print only (the figure goes to a temp dir)"
    )
    args = ap.parse_args(argv)
    numba.set_num_threads(1)
    load0, t0, c0 = loadavg(), time.perf_counter(), time.process_time()
    tmp = tc.scratch_dir()
    log(f"tradeoff {'--quick ' if args.quick else ''}(load average {load0})")
    warm_up(tmp)
    log("rebound ...")
    rb, rb_ref = rebound_points(tmp, args.quick)
    log("pull-off ...")
    po = pull_off_points(args.quick)
    log("chain ...")
    ch_pts = chain_points(args.quick)
    log("uniaxial ...")
    ux, ux_ref = uniaxial_points(args.quick)
    pts = rb + po + ch_pts + ux
    choice = choose(pts)
    log("verifying the choices at dt: auto ...")
    ctx = {
        "crit": {c: ps[0].critical_dt for c, ps in by_case(pts).items()},
        "tmp": tmp,
        "plateau": rb_ref["plateau"],
        "t_c": rb_ref["t_c"],
        "spec": ux_ref["spec"],
        "uref": ux_ref["ref"],
    }
    checks = verify(choice, ctx, tuple(choice))
    need = zeta1_needed_dt(rb_ref)
    crit1 = next(p.critical_dt for p in rb if p.case == ZETA1)
    figure = tmp / "tradeoff.png" if args.no_write else FIGURE
    plot(pts, figure)
    elapsed, cpu = time.perf_counter() - t0, time.process_time() - c0
    load1 = loadavg()
    mode = "python benchmarks/tradeoff.py" + (" --quick" if args.quick else "")
    body = [
        "## Speed against accuracy (`python benchmarks/tradeoff.py [--quick]`)",
        "",
        f"This run: `{mode}`, {elapsed:.0f} s wall, {cpu:.0f} s CPU. Machine: {os.cpu_count()} "
        f"CPUs ({platform.machine()}), Python {platform.python_version()}, numba "
        f"{numba.__version__}, one thread; load average {load0} at the start, {load1} at the "
        "end (shared machine). **Cost is CPU time** (`time.process_time`) of the stepping "
        "alone, kernels warm; wall time is shown next to it; contact-steps/s is on CPU time. "
        f"Core: {source_state()}.",
        "",
        "References:",
        f"* rebound ζ=1: V'/V plateau = {rb_ref['plateau']:.5f}, the Richardson extrapolation "
        f"(fitted order {rb_ref['order']:.2f}) of exact runs at Δt = "
        + ", ".join(f"{d:.3g} s → {v:.5f}" for d, v in rb_ref["fine"])
        + ". Its error (marked *) stays above 1% at every grid Δt and is left out of the "
        f"rules; from the fit it reaches 1% at Δt ≈ {need:.2g} s = {need / crit1:.2g} "
        "critical_dt.",
        f"* rebound ζ=0: analytic V'/V = 1 and t_c = 2.9433 δ_max/v = {rb_ref['t_c'] * 1e3:.5g} "
        f"ms (δ_max = {rb_ref['delta_max']:.5g} cm), docs/MODEL.md",
        "* pull-off: the closed form of §4c at the δ0 the build reached (within s/2 of the "
        "nominal 0.01 / 0.001; relative pull speed 0.9 cm/s, every degree of freedom "
        "prescribed, so Δt only sets the overlap step s = 0.9 Δt).",
        f"* chain: v3/P = 5d²/(4K_θ) + 1/K_s = {tc.CHAIN_CLOSED:.5g} cm/dyn, §4d, after 2 s "
        "of settling under ζ = 1.",
        f"* uniaxial Type 1 (width 1.5 cm, 60 discs, one specimen prepared at the paper's Δt, "
        f"{ux_ref['prep_cpu']:.1f} s CPU): the run at Δt/{1 / ux_ref['factor']:g} with exact "
        f"integration (peak P = {ux_ref['peak']:.5g} dyn at H = {ux_ref['h_peak']:.4f} cm, "
        f"{ux_ref['cpu']:.1f} s CPU). 'H at peak' is relative to the platen travel at the "
        f"reference peak ({ux_ref['travel']:.4f} cm); 'P-H RMS' to the reference peak."
        + (
            " --quick runs Δt ≥ Δt/4 and integration exact, sampled 4, 16, 64 only."
            if args.quick
            else ""
        )
        + f" The test ends at the example's stop ({ux_ref['stop']})"
        + (
            "; the reference ends at the overlap guard (OverlapTooLarge, δ > r/2) after its "
            "peak: a run that does so after the reference peak has crushed the specimen, the "
            "end of the test and not an instability"
            if ux_ref["overlap_end"]
            else ""
        )
        + (
            "; the maximum of P sits near the end of the travel"
            if ux_ref["h_peak"] - ux_ref["h_end"] < 0.2 * ux_ref["travel"]
            else ""
        )
        + ". **Floor**: an error below the reference's own uncertainty is not resolved. "
        "The reference run at 0.9× and 0.8× its step differs from it by "
        + "; ".join(
            f"{m} {' / '.join(pct(tw[m]) for tw in ux_ref['twins'] if tw)}%"
            for m in ux_ref["floor"]
        )
        + " (the sub-step timing of individual bond breaks; a 1e-9 change of the step "
        "changes nothing), and at 2× its step by "
        + "; ".join(f"{m} {pct(v)}%" for m, v in ux_ref["conv"].items())
        + " (its own step error, first order). The floor is sqrt(mean(twin²) + (2× step)²) "
        "per metric; the table shows each raw error and, in brackets, the part beyond the "
        "floor, sqrt(max(0, e² − floor²)); the rules use the bracketed part.",
        "",
        "A pull-off's energy balance closes through the rupture: the energy that the "
        "failing points' springs held is booked as dissipated at the step they fail "
        f"(docs/AMBIGUITIES.md C7; the work done on the bond: {rupture_work(po)}).",
        "",
        "'stable' = no NumericalError, no energy blow-up (the runner's guard, 10× the energy "
        "scale), energy created below the energy scale (chain, uniaxial) and, for the rebound, "
        "V'/V ≤ 1 (ζ=1) or ≤ 1.01 (ζ=0). 'energy bal.' is "
        "|error| / scale as the runner computes it. Points above critical_dt run with "
        "`allow_unstable: true` (the rebound through `cem_core.run`).",
        "",
        "### Choices",
        "",
        choice_text(choice, pts),
        "",
        recommended(choice),
        "",
        'Verification: every case run at dt = dt_safety × its critical_dt (what `dt: "auto"` '
        "runs) with the chosen integration:",
        "",
        verification_table(checks, choice),
        "",
        "![error against cost](../docs/figures/tradeoff.png)",
        "",
        "### Tables",
        "",
        case_tables(pts),
    ]
    text = "\n".join(body)
    print(text)
    for f in [*tmp.glob("*.h5"), *tmp.glob("*.xmf")]:  # the rebound runs' files
        f.unlink()
    if not args.no_write:
        if not any(tmp.iterdir()):
            tmp.rmdir()
        write_section("tradeoff", text)
        log(f"wrote {RESULTS} and {FIGURE}")
    else:
        log(f"figure: {figure}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
